"""The Mitsuba 3 rig: three calibrated cameras and one projector, as in the thesis (Ch. 5.1).

Modules, one topic each:

- ``config``        rig configs: presets, TOML, validation (no Mitsuba);
- ``projector``     the projector's pattern and its closed-form irradiance law (no Mitsuba);
- ``mitsuba_env``   the one place that selects Mitsuba's variant and checks its LLVM;
- ``camera_convert`` OpenCV cameras <-> the parameters of Mitsuba's ``perspective`` sensor;
- ``scene``         a scene built once per mesh, updated through ``mi.traverse``;
- ``soft_normals``  the diffusion-softened shading normals of the ``soft`` skin model;
- ``sensor``        exposure, photon and read noise, the sRGB curve and quantisation (seeded);
- ``render``        one expression's views: RGB and the per-pixel truth (AOVs);
- ``relight``       a one-camera renderer for validation (relighting with an optional normal map);
- ``analytic``      an analytic head (a UV sphere with markers and wrinkles) for self-tests.

UV-space maps (texel -> triangle, barycentrics) and the tangent-space encoding of normal maps
are the method's own (facedetail.geometry.surface_maps, raster and tangent_space), so the truth
and the reconstruction map UV space and encode normal maps identically.
"""
