# The embedded procedural house world (DESIGN §3.1), the default.
name: house
world: house_default  # a folder under envs/ with its manifest
