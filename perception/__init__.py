"""Perception: find, recognise, measure and track the red target in rig frames.

Imports `hw` and third-party libraries only. Modules: `itti_saliency` and `hc_saliency`
(bottom-up attention maps), `attention` (winner-take-all with inhibition of return),
`target_model` (the learned colour model: is this region the target?), `superpixels`
(SLIC refinement of the region and its centre), `bearing` (pixel -> azimuth/elevation,
stereo triangulation, the size and ground-plane ranges of one eye), `mono_range` (which
of them one eye's range comes from), `target_size` (learning the target's size and the
detections' width bias), `tracker` (colour particle filter),
`pipeline` (all of it per `hw.interface.Frame`, which carries no ground truth) and
`scan_decision` (which image of a search scan holds the target).
"""
