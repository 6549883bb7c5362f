"""Synthetic stereo data: procedural street scenes and domain-randomised scenes.

One module per concern; import from them (this file imports nothing, so a stage depends only
on the modules it uses):

- ``scene``: street layout as axis-aligned rectangles;
- ``raycast``: camera rays and the Z-buffer (``cast``);
- ``textures``: procedural materials (``material_albedo``);
- ``shading``: lighting, ``shade``, the ego hood, the sensor (``to_image``);
- ``render``: ``render_stereo_frame``, ``StereoFrame``, occlusion;
- ``randomised``: FlyingThings3D-like random scenes (``render_randomised_frame``).

The renderer's views are measured by ``depthloop.stereo.matcher``, the product's own matcher.
"""
