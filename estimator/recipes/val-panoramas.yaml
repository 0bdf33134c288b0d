# Validation (seeds 71000+) and test (82000+ to 96000+ were scored once each for issue #29; next 98000+) panoramas of the held-out park
# scene family under Blender's physically based MULTIPLE_SCATTERING sky, which no training recipe draws from.
# `sunlit eval estimator --method fused --paths pan,static,random` cuts each into the footage users bring: a
# continuous pan of 50-100 deg, a locked-off plate and eight random views, the sun in frame in at most a third
# of the pans and plates (estimator.panoseq.cut_path). 768 px so that a 50-80 deg view keeps ~1.5x the
# estimators' 160 px working width; clouds on half the skies, 40 % low suns.
scene: {kind: park}
sky: {model: multiple_scattering, turbidity: [2.0, 8.0], cloud_probability: 0.5, cloud_coverage: [0.1, 0.7]}
sun: {elevation_deg: [3.0, 70.0], low_probability: 0.4, low_elevation_deg: [1.0, 15.0]}
output: {kind: panorama, panorama_width: 768}
image: {samples: 16, denoise: true, normal: false, depth: false, filter_width_px: 1.5, world_map_resolution: 256}
