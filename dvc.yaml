# The paper and the best fills. The learned guided family is a pipeline of its own,
# experiments/guided/dvc.yaml (dvc repro experiments/guided/dvc.yaml), run after this one.
# synthesize -> prepare -> train@1 -> predict@1 -> fill@1 -> ... -> fill@K -> train_completion
#   -> evaluate, figures
# synthesize_shifted (a camera no model trains on) -> evaluate_shifted
# real_frames (real stereo pairs with ground truth, a test set) -> evaluate_real
# synthesize_randomised (FlyingThings3D-like scenes, random rigs) -> data/randomised
#   -> calibrate_confidence (the classical fills' expected-error table) -> evaluate*
# Paths live here and reach the code on the command line. Each stage lists the params keys it
# reads and every project module it imports (tests/unit/test_dvc_yaml.py checks the modules).
stages:
  synthesize:
    cmd: python -m stages.synthesize --out data/synthetic
    deps:
      - stages/synthesize.py
      - depthloop/data/synthetic/raycast.py
      - depthloop/data/synthetic/render.py
      - depthloop/data/synthetic/scene.py
      - depthloop/stereo/matcher.py
      - depthloop/data/synthetic/shading.py
      - depthloop/data/synthetic/textures.py
      - depthloop/errors.py
      - depthloop/io/cityscapes.py
      - depthloop/params.py
      - depthloop/pipeline/synthesize.py
      - depthloop/io/atomic.py
      - depthloop/io/guards.py
      - depthloop/io/temporaries.py
    params:
      - data.source  # cityscapes: writes a placeholder instead of rendering
      - synthesize
    outs:
      - data/synthetic

  synthesize_shifted:
    cmd: python -m stages.synthesize --section shifted --out data/shifted
    deps:
      - stages/synthesize.py
      - depthloop/data/synthetic/raycast.py
      - depthloop/data/synthetic/render.py
      - depthloop/data/synthetic/scene.py
      - depthloop/stereo/matcher.py
      - depthloop/data/synthetic/shading.py
      - depthloop/data/synthetic/textures.py
      - depthloop/errors.py
      - depthloop/io/cityscapes.py
      - depthloop/params.py
      - depthloop/pipeline/synthesize.py
      - depthloop/io/atomic.py
      - depthloop/io/guards.py
      - depthloop/io/temporaries.py
    params:
      - synthesize.baseline_m
      - synthesize.block_size
      - synthesize.workers
      - shifted
    outs:
      - data/shifted

  synthesize_randomised:
    cmd: python -m stages.synthesize_randomised --out data/randomised
    deps:
      - stages/synthesize_randomised.py
      - depthloop/data/synthetic/randomised.py
      - depthloop/data/synthetic/raycast.py
      - depthloop/data/synthetic/render.py
      - depthloop/data/synthetic/scene.py
      - depthloop/stereo/matcher.py
      - depthloop/data/synthetic/shading.py
      - depthloop/data/synthetic/textures.py
      - depthloop/errors.py
      - depthloop/io/cityscapes.py
      - depthloop/params.py
      - depthloop/pipeline/synthesize.py
      - depthloop/pipeline/synthesize_randomised.py
      - depthloop/io/atomic.py
      - depthloop/io/guards.py
      - depthloop/io/temporaries.py
    params:
      - randomised.width
      - randomised.height
      - randomised.seed
      - randomised.frames
      - randomised.workers
      - randomised.fx_px
      - randomised.baseline_m
      - randomised.nearest_disparity_px
      - randomised.background_disparity_px
      - randomised.objects
      - randomised.plain_probability
      - randomised.search_margin_px
      - randomised.block_size
    outs:
      - data/randomised

  calibrate_confidence:
    cmd: >-
      python -m stages.calibrate_confidence --frames data/randomised
      --table models/confidence.json --metrics metrics/calibrate_confidence.json
    deps:
      - data/randomised
      - stages/calibrate_confidence.py
      - depthloop/fill/classical.py
      - depthloop/data/dataset.py
      - depthloop/errors.py
      - depthloop/fill/confidence.py
      - depthloop/fill/filler.py
      - depthloop/fill/algorithm1.py
      - depthloop/fill/inference.py
      - depthloop/fill/stereo.py
      - depthloop/io/cityscapes.py
      - depthloop/network/checkpoint.py
      - depthloop/network/encodings.py
      - depthloop/network/unet.py
      - depthloop/params.py
      - depthloop/pipeline/calibrate.py
      - depthloop/stereo/holes.py
      - depthloop/stereo/matcher.py
      - depthloop/fill/level.py
      - depthloop/data/hiding.py
      - depthloop/fill/candidates.py
      - depthloop/io/atomic.py
      - depthloop/io/guards.py
      - depthloop/io/temporaries.py
    params:
      - confidence
    outs:
      - models/confidence.json
      - metrics/calibrate_confidence.json:
          cache: false

  real_frames:
    cmd: python -m stages.real_frames --out data/real
    deps:
      - stages/real_frames.py
      - depthloop/data/real_frames.py
      - depthloop/data/synthetic/raycast.py
      - depthloop/data/synthetic/render.py
      - depthloop/data/synthetic/scene.py
      - depthloop/stereo/matcher.py
      - depthloop/data/synthetic/shading.py
      - depthloop/data/synthetic/textures.py
      - depthloop/errors.py
      - depthloop/io/calibration.py
      - depthloop/io/cityscapes.py
      - depthloop/io/middlebury.py
      - depthloop/io/pfm.py
      - depthloop/params.py
      - depthloop/pipeline/real_frames.py
      - depthloop/pipeline/synthesize.py
      - depthloop/io/atomic.py
      - depthloop/io/guards.py
      - depthloop/io/temporaries.py
    params:
      - real.frames
      - real.matchers
      - synthesize.block_size  # the same SGBM window as the embedded data
    outs:
      - data/real

  prepare:
    cmd: >-
      python -m stages.prepare --synthetic data/synthetic --prepared data/prepared
      --gen0 data/gen_0 --panels metrics/panels/prepare --metrics metrics/prepare.json
    deps:
      - data/synthetic
      - stages/prepare.py
      - depthloop/accuracy.py
      - depthloop/errors.py
      - depthloop/io/cityscapes.py
      - depthloop/io/panels.py
      - depthloop/params.py
      - depthloop/pipeline/prepare.py
      - depthloop/io/atomic.py
      - depthloop/io/guards.py
      - depthloop/io/temporaries.py
    params:
      - data
      - prepare
    outs:
      - data/prepared
      - data/gen_0
      - metrics/panels/prepare:
          cache: false
      - metrics/prepare.json:
          cache: false

  train:
    foreach: ${loop.iterations}
    do:
      cmd: >-
        python -m stages.train --k ${key} --prepared data/prepared
        --target data/gen_${item.prev} --model models/unet_${key}.pt
        --log metrics/train/iter_${key}.tsv --resume models/resume_${key}.pt
      deps:
        - data/prepared
        - data/gen_${item.prev}
        - stages/train.py
        - depthloop/accuracy.py
        - depthloop/data/dataset.py
        - depthloop/device.py
        - depthloop/errors.py
        - depthloop/io/cityscapes.py
        - depthloop/network/checkpoint.py
        - depthloop/network/encodings.py
        - depthloop/network/unet.py
        - depthloop/params.py
        - depthloop/pipeline/train.py
        - depthloop/training/distributed.py
        - depthloop/training/fit.py
        - depthloop/training/trainer.py
        - depthloop/io/atomic.py
        - depthloop/io/guards.py
        - depthloop/io/temporaries.py
        - depthloop/data/hiding.py
        - depthloop/stereo/holes.py
      params:  # key by key: train.num_workers changes no result, so it reruns nothing
        - train.epochs
        - train.batch_size
        - train.lr
        - train.base_width
        - train.depth
        - train.loss
        - train.target_scale
        - train.seed
        - train.nproc
        - train.device
      outs:
        - models/unet_${key}.pt
      plots:
        - metrics/train/iter_${key}.tsv:
            cache: false
            x: epoch

  predict:
    foreach: ${loop.iterations}
    do:
      cmd: >-
        python -m stages.predict --k ${key} --model models/unet_${key}.pt
        --prepared data/prepared --out data/pred_${key}
      deps:
        - models/unet_${key}.pt
        - data/prepared
        - stages/predict.py
        - depthloop/data/dataset.py
        - depthloop/device.py
        - depthloop/errors.py
        - depthloop/fill/algorithm1.py
        - depthloop/fill/inference.py
        - depthloop/io/cityscapes.py
        - depthloop/network/checkpoint.py
        - depthloop/network/encodings.py
        - depthloop/network/unet.py
        - depthloop/params.py
        - depthloop/pipeline/predict.py
        - depthloop/pipeline/sharding.py
        - depthloop/io/atomic.py
        - depthloop/io/guards.py
        - depthloop/io/temporaries.py
        - depthloop/data/hiding.py
        - depthloop/stereo/holes.py
      params:
        - predict
        - train.device
      outs:
        - data/pred_${key}

  fill:
    foreach: ${loop.iterations}
    do:
      cmd: >-
        python -m stages.fill --k ${key} --gen0 data/gen_0 --prediction data/pred_${key}
        --target data/gen_${item.prev} --prepared data/prepared --out data/gen_${key}
        --metrics metrics/iter_${key}.json --scores metrics/scores/iter_${key}.json
        --panels metrics/panels/iter_${key}
      deps:
        - data/gen_0
        - data/gen_${item.prev}
        - data/pred_${key}
        - data/prepared
        - stages/fill.py
        - depthloop/accuracy.py
        - depthloop/errors.py
        - depthloop/evaluation/metrics.py
        - depthloop/fill/algorithm1.py
        - depthloop/io/cityscapes.py
        - depthloop/io/panels.py
        - depthloop/params.py
        - depthloop/pipeline/fill.py
        - depthloop/pipeline/scoring.py
        - depthloop/pipeline/sharding.py
        - depthloop/stereo/holes.py
        - depthloop/io/atomic.py
        - depthloop/io/guards.py
        - depthloop/io/temporaries.py
      params:
        - predict.workers
        - prepare.panels
      outs:
        - data/gen_${key}
        - metrics/panels/iter_${key}:
            cache: false
        - metrics/scores/iter_${key}.json:
            cache: false
      metrics:
        - metrics/iter_${key}.json:
            cache: false

  train_completion:
    cmd: >-
      python -m stages.train_completion --prepared data/prepared --gen0 data/gen_0
      --target data/gen_${loop.final} --loop-model models/unet_${loop.final}.pt
      --model models/completion.pt --log metrics/train/completion.tsv
      --metrics metrics/completion.json --scores metrics/scores/completion.json
      --resume models/resume_completion.pt
    deps:
      - data/prepared
      - data/gen_0
      - data/gen_${loop.final}
      - models/unet_${loop.final}.pt
      - stages/train_completion.py
      - depthloop/accuracy.py
      - depthloop/data/dataset.py
      - depthloop/device.py
      - depthloop/errors.py
      - depthloop/evaluation/metrics.py
      - depthloop/evaluation/timing.py
      - depthloop/fill/algorithm1.py
      - depthloop/fill/inference.py
      - depthloop/io/cityscapes.py
      - depthloop/network/checkpoint.py
      - depthloop/network/encodings.py
      - depthloop/network/unet.py
      - depthloop/params.py
      - depthloop/pipeline/completion.py
      - depthloop/pipeline/scoring.py
      - depthloop/training/distributed.py
      - depthloop/training/fit.py
      - depthloop/training/trainer.py
      - depthloop/stereo/holes.py
      - depthloop/io/atomic.py
      - depthloop/io/guards.py
      - depthloop/io/temporaries.py
      - depthloop/data/hiding.py
    params:
      - completion
      - loop.final
      - train.target_scale
      - train.num_workers
      - train.nproc
      - train.device
    outs:
      - models/completion.pt
      - metrics/scores/completion.json:
          cache: false
    plots:
      - metrics/train/completion.tsv:
          cache: false
          x: epoch
    metrics:
      - metrics/completion.json:
          cache: false

  evaluate:
    cmd: >-
      python -m stages.evaluate --prepared data/prepared --gen0 data/gen_0
      --final data/gen_${loop.final} --loop-model models/unet_${loop.final}.pt
      --completion-model models/completion.pt --metrics metrics/evaluate.json
      --plot metrics/hole_mae/evaluate.csv --panels metrics/panels/evaluate
      --confidence-table models/confidence.json
    deps:
      - data/prepared
      - data/gen_0
      - data/gen_${loop.final}
      - models/unet_${loop.final}.pt
      - models/completion.pt
      - models/confidence.json
      - stages/evaluate.py
      - depthloop/accuracy.py
      - depthloop/fill/classical.py
      - depthloop/data/dataset.py
      - depthloop/stereo/matcher.py
      - depthloop/errors.py
      - depthloop/evaluation/metrics.py
      - depthloop/evaluation/timing.py
      - depthloop/fill/confidence.py
      - depthloop/fill/filler.py
      - depthloop/fill/algorithm1.py
      - depthloop/fill/inference.py
      - depthloop/fill/stereo.py
      - depthloop/io/cityscapes.py
      - depthloop/io/panels.py
      - depthloop/network/checkpoint.py
      - depthloop/network/encodings.py
      - depthloop/stereo/holes.py
      - depthloop/network/unet.py
      - depthloop/params.py
      - depthloop/pipeline/evaluate.py
      - depthloop/pipeline/scoring.py
      - depthloop/fill/level.py
      - depthloop/data/hiding.py
      - depthloop/fill/candidates.py
      - depthloop/io/atomic.py
      - depthloop/io/guards.py
      - depthloop/io/temporaries.py
      - depthloop/evaluation/method_panels.py
      - depthloop/pipeline/methods.py
    params:
      - evaluate
      - completion.timing_frames
      - loop.final
    outs:
      - metrics/panels/evaluate:
          cache: false
      - metrics/evaluate.json:
          cache: false
    plots:
      - metrics/hole_mae/evaluate.csv:
          cache: false
          template: bar_horizontal
          x: hole_mae_px
          y: method

  evaluate_shifted:
    cmd: >-
      python -m stages.evaluate --prepared data/shifted --gen0 data/shifted
      --loop-model models/unet_${loop.final}.pt --completion-model models/completion.pt
      --metrics metrics/evaluate_shifted.json --plot metrics/hole_mae/evaluate_shifted.csv
      --panels metrics/panels/evaluate_shifted --confidence-table models/confidence.json
    deps:
      - data/shifted
      - models/unet_${loop.final}.pt
      - models/completion.pt
      - models/confidence.json
      - stages/evaluate.py
      - depthloop/accuracy.py
      - depthloop/fill/classical.py
      - depthloop/data/dataset.py
      - depthloop/stereo/matcher.py
      - depthloop/errors.py
      - depthloop/evaluation/metrics.py
      - depthloop/evaluation/timing.py
      - depthloop/fill/confidence.py
      - depthloop/fill/filler.py
      - depthloop/fill/algorithm1.py
      - depthloop/fill/inference.py
      - depthloop/fill/stereo.py
      - depthloop/io/cityscapes.py
      - depthloop/io/panels.py
      - depthloop/network/checkpoint.py
      - depthloop/network/encodings.py
      - depthloop/stereo/holes.py
      - depthloop/network/unet.py
      - depthloop/params.py
      - depthloop/pipeline/evaluate.py
      - depthloop/pipeline/scoring.py
      - depthloop/fill/level.py
      - depthloop/data/hiding.py
      - depthloop/fill/candidates.py
      - depthloop/io/atomic.py
      - depthloop/io/guards.py
      - depthloop/io/temporaries.py
      - depthloop/evaluation/method_panels.py
      - depthloop/pipeline/methods.py
    params:
      - evaluate
      - completion.timing_frames
      - loop.final
    outs:
      - metrics/panels/evaluate_shifted:
          cache: false
      - metrics/evaluate_shifted.json:
          cache: false
    plots:
      - metrics/hole_mae/evaluate_shifted.csv:
          cache: false
          template: bar_horizontal
          x: hole_mae_px
          y: method

  evaluate_real:
    cmd: >-
      python -m stages.evaluate --prepared data/real --gen0 data/real
      --loop-model models/unet_${loop.final}.pt --completion-model models/completion.pt
      --metrics metrics/evaluate_real.json --plot metrics/hole_mae/evaluate_real.csv
      --panels metrics/panels/evaluate_real --frame-panels --group-by-city
      --confidence-table models/confidence.json
    deps:
      - data/real
      - models/unet_${loop.final}.pt
      - models/completion.pt
      - models/confidence.json
      - stages/evaluate.py
      - depthloop/accuracy.py
      - depthloop/fill/classical.py
      - depthloop/data/dataset.py
      - depthloop/stereo/matcher.py
      - depthloop/errors.py
      - depthloop/evaluation/metrics.py
      - depthloop/evaluation/timing.py
      - depthloop/fill/confidence.py
      - depthloop/fill/filler.py
      - depthloop/fill/algorithm1.py
      - depthloop/fill/inference.py
      - depthloop/fill/stereo.py
      - depthloop/io/cityscapes.py
      - depthloop/io/panels.py
      - depthloop/network/checkpoint.py
      - depthloop/network/encodings.py
      - depthloop/stereo/holes.py
      - depthloop/network/unet.py
      - depthloop/params.py
      - depthloop/pipeline/evaluate.py
      - depthloop/pipeline/scoring.py
      - depthloop/fill/level.py
      - depthloop/data/hiding.py
      - depthloop/fill/candidates.py
      - depthloop/io/atomic.py
      - depthloop/io/guards.py
      - depthloop/io/temporaries.py
      - depthloop/evaluation/method_panels.py
      - depthloop/pipeline/methods.py
    params:
      - evaluate
      - completion.timing_frames
      - loop.final
    outs:
      - metrics/panels/evaluate_real:
          cache: false
      - metrics/evaluate_real.json:
          cache: false
    plots:
      - metrics/hole_mae/evaluate_real.csv:
          cache: false
          template: bar_horizontal
          x: hole_mae_px
          y: method

  figures:
    cmd: >-
      python -m stages.figures --logs "metrics/train/iter_{k}.tsv" --out metrics/figure11.png
    deps:
      # the folder of the iterations' logs: a stage's deps cannot follow K one by one, and the
      # folder also holds completion.tsv, so this stage runs after train_completion
      - metrics/train
      - stages/figures.py
      - depthloop/errors.py
      - depthloop/evaluation/figures.py
      - depthloop/params.py
      - depthloop/io/atomic.py
      - depthloop/io/guards.py
      - depthloop/io/temporaries.py
    params:
      - loop.iterations
    plots:
      - metrics/figure11.png:
          cache: false

# Figure 11 is stages.figures' PNG above; each train@k declares its own log as a plot too, so
# `dvc plots show` draws one chart per iteration whatever K is.
plots:
  - metrics/panels
