"""How the world looks to the rig: scenes, renderers, the simulated rig, sensor, datasets.

`import synth` loads neither pyrender nor bpy; backends import them when used.
"""
