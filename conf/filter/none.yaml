# Keep every demonstration
name: none
