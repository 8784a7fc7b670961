# The seed's Figure 3.2 / 3.3 rules applied deterministically (no LLM); colours read from the images
name: template
strings: 4
grasp_type: null     # set when the base prompt names the content, not the object ("pour water ...")
target_type: null
