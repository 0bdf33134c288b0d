# Training panoramas of the second shipped models (realistic training data): 1650 panoramas of dataset seed
# 2000; both trainers hold every 11th back for validation (early stopping, best epoch), leaving 1500 to train
# on. 41 min on the 2-core CPU with 2 workers (1.48 s a panorama, 2026-12-17; 3.8 s on the slow day of
# 2026-12-16), then the fine-tuning of `make finetune-v2`: the e2e model 25 min on 2026-12-17 (58 min on the
# slow day), the four-stage network about 24 min; or 56 min from scratch on a fast day (`make models-v2`).
# Kept out of training on purpose, for validation and test: the park scene family and Blender's
# MULTIPLE_SCATTERING sky (estimator/recipes/val-sequences.yaml).
# 8 samples at 384 px instead of 16 at 512: 1.7x the panoramas per hour; the frames the networks see differ by
# 35.6 dB PSNR and the shipped four-stage model's answer moves by 0.9 deg (median), against its 36.6 deg error.
scene: {kind: varied, albedo_model: measured, texture_probability: 0.7}
sun:
  elevation_deg: [15.0, 88.0]
  low_probability: 0.33  # a third of the suns below 15 deg
  low_elevation_deg: [1.0, 15.0]
  angle_deg: [0.5, 2.0]
  behind_cloud_probability: 0.3  # of the clouded skies
sky:
  model: random
  random_models: [preetham, hosek_wilkie, lm, single_scattering]
  turbidity: [2.0, 8.0]
  cloud_probability: 0.6
  cloud_coverage: [0.05, 0.75]
camera: {height_m: [1.4, 2.0], clearance_m: 1.0}
output: {kind: panorama, panorama_width: 384}
# A 256 x 256 world importance map instead of Blender's automatic one: the scene sync of an image or
# scattering sky with clouds falls from 11-13 s to 0.2 s, 2.7x the panoramas per minute on those skies, and the
# frames stay within 49.5 dB PSNR (the shipped model's answer moves 0.1 deg). The denoiser's fast prefilter and
# quality: 1.39x the panoramas per minute again, 38.5 dB, the answer moves 0.7 deg (docs/eval/render-cuts.txt).
image: {samples: 8, denoise: true, denoise_quality: fast, normal: false, depth: false, filter_width_px: 1.5,
        world_map_resolution: 256}
