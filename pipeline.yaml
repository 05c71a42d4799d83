# The C2Dex pipeline. Tasks are plain functions in tasks/; datasets/ holds the adapters.
# `c2dex run` computes what is missing or stale; docs/engine.md describes every field.
paths: {tasks: tasks, datasets: datasets, cache: cache, results: results}

datasets:
  synth: {adapter: synthetic, root: data/synth}

params:
  frames:
    image_format: jpg
    jpeg_quality: 92
    resample: false        # a video/perception frame-count mismatch is an error unless true

variants:
  full: {}

defaults: {dataset: synth, variants: [full], targets: [perception]}

tasks:
  frames:
    fn: tasks/frames.py:extract_frames
    inputs: [source]
    params: [frames]
  perception:
    fn: tasks/perception.py:import_perception
    inputs: [source]
  ground_truth:
    fn: tasks/perception.py:import_ground_truth
    inputs: [source]

targets:
  perception: [frames, perception, ground_truth]
