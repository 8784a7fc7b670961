# mesh=sim: the true object mesh from the sim's object library (object frame)
name: sim
