# The learned guided family, opt in: dvc repro experiments/guided/dvc.yaml (it runs the default
# pipeline's stages it reads first). It reads the default pipeline's prepared tree, test sets
# and confidence table, and writes its own models and metrics beside this file; its evaluate
# stages score its fillers on the same holes as the default's, row keys guided_<name> and
# gated_<name>. Commands run from the repository root (wdir), with its params.yaml (guided).
# prepare -> train_guided@gt, train_guided@self -> evaluate_guided, evaluate_guided_shifted,
#   evaluate_guided_real
vars:
  - ../../params.yaml
stages:
  train_guided:
    foreach: ${guided.supervisions}
    do:
      wdir: ../..
      cmd: >-
        python -m stages.train_guided --name ${key} --prepared data/prepared --gen0 data/gen_0
        --model experiments/guided/models/${key}.pt
        --log experiments/guided/metrics/train/guided_${key}.tsv
        --resume experiments/guided/models/resume_${key}.pt --randomised data/randomised
      deps:
        - data/prepared
        - data/gen_0
        - data/randomised
        - stages/train_guided.py
        - depthloop/accuracy.py
        - depthloop/fill/classical.py
        - depthloop/data/dataset.py
        - depthloop/data/hiding.py
        - depthloop/device.py
        - depthloop/errors.py
        - depthloop/fill/candidates.py
        - depthloop/io/cityscapes.py
        - depthloop/learned/dataset.py
        - depthloop/learned/encoding.py
        - depthloop/learned/loss.py
        - depthloop/learned/train.py
        - depthloop/network/checkpoint.py
        - depthloop/network/encodings.py
        - depthloop/network/unet.py
        - depthloop/params.py
        - depthloop/stereo/holes.py
        - depthloop/training/distributed.py
        - depthloop/training/fit.py
        - depthloop/training/trainer.py
        - depthloop/io/atomic.py
        - depthloop/io/guards.py
        - depthloop/io/temporaries.py
      params:
        - guided.supervisions
        - guided.base_width
        - guided.depth
        - guided.separable
        - guided.epochs
        - guided.batch_size
        - guided.lr
        - guided.photometric_weight
        - guided.residual_fraction
        - guided.use_randomised
        - guided.seed
        - train.num_workers  # hidden_measurements draws its hole shapes in the loader workers
        - train.nproc
        - train.device
      outs:
        - experiments/guided/models/${key}.pt
      plots:
        - experiments/guided/metrics/train/guided_${key}.tsv:
            cache: false
            x: epoch

  evaluate_guided:
    wdir: ../..
    cmd: >-
      python -m stages.evaluate_guided --prepared data/prepared --gen0 data/gen_0
      --final data/gen_${loop.final} --guided experiments/guided/models
      --confidence-table models/confidence.json
      --metrics experiments/guided/metrics/evaluate.json
      --plot experiments/guided/metrics/hole_mae/evaluate.csv
      --panels experiments/guided/metrics/panels/evaluate
    deps:
      - data/prepared
      - data/gen_0
      - data/gen_${loop.final}
      - experiments/guided/models
      - models/confidence.json
      - stages/evaluate_guided.py
      - depthloop/accuracy.py
      - depthloop/fill/classical.py
      - depthloop/data/dataset.py
      - depthloop/data/hiding.py
      - depthloop/errors.py
      - depthloop/evaluation/metrics.py
      - depthloop/evaluation/timing.py
      - depthloop/fill/candidates.py
      - depthloop/fill/confidence.py
      - depthloop/fill/filler.py
      - depthloop/fill/algorithm1.py
      - depthloop/fill/inference.py
      - depthloop/fill/level.py
      - depthloop/fill/runtime.py
      - depthloop/fill/stereo.py
      - depthloop/io/cityscapes.py
      - depthloop/io/panels.py
      - depthloop/learned/encoding.py
      - depthloop/learned/filler.py
      - depthloop/learned/gated.py
      - depthloop/learned/guided.py
      - depthloop/network/checkpoint.py
      - depthloop/network/encodings.py
      - depthloop/network/export.py
      - depthloop/network/summed_skips.py
      - depthloop/network/unet.py
      - depthloop/params.py
      - depthloop/pipeline/evaluate.py
      - depthloop/pipeline/scoring.py
      - depthloop/stereo/holes.py
      - depthloop/stereo/matcher.py
      - depthloop/io/atomic.py
      - depthloop/io/guards.py
      - depthloop/io/temporaries.py
      - depthloop/evaluation/method_panels.py
      - depthloop/pipeline/methods.py
    params:
      - evaluate
      - completion.timing_frames
      - guided.supervisions
    outs:
      - experiments/guided/metrics/evaluate.json:
          cache: false
      - experiments/guided/metrics/panels/evaluate:
          cache: false
    plots:
      - experiments/guided/metrics/hole_mae/evaluate.csv:
          cache: false
          template: bar_horizontal
          x: hole_mae_px
          y: method

  evaluate_guided_shifted:
    wdir: ../..
    cmd: >-
      python -m stages.evaluate_guided --prepared data/shifted --gen0 data/shifted
      --guided experiments/guided/models --confidence-table models/confidence.json
      --metrics experiments/guided/metrics/evaluate_shifted.json
      --plot experiments/guided/metrics/hole_mae/evaluate_shifted.csv
      --panels experiments/guided/metrics/panels/evaluate_shifted
    deps:
      - data/shifted
      - experiments/guided/models
      - models/confidence.json
      - stages/evaluate_guided.py
      - depthloop/accuracy.py
      - depthloop/fill/classical.py
      - depthloop/data/dataset.py
      - depthloop/data/hiding.py
      - depthloop/errors.py
      - depthloop/evaluation/metrics.py
      - depthloop/evaluation/timing.py
      - depthloop/fill/candidates.py
      - depthloop/fill/confidence.py
      - depthloop/fill/filler.py
      - depthloop/fill/algorithm1.py
      - depthloop/fill/inference.py
      - depthloop/fill/level.py
      - depthloop/fill/runtime.py
      - depthloop/fill/stereo.py
      - depthloop/io/cityscapes.py
      - depthloop/io/panels.py
      - depthloop/learned/encoding.py
      - depthloop/learned/filler.py
      - depthloop/learned/gated.py
      - depthloop/learned/guided.py
      - depthloop/network/checkpoint.py
      - depthloop/network/encodings.py
      - depthloop/network/export.py
      - depthloop/network/summed_skips.py
      - depthloop/network/unet.py
      - depthloop/params.py
      - depthloop/pipeline/evaluate.py
      - depthloop/pipeline/scoring.py
      - depthloop/stereo/holes.py
      - depthloop/stereo/matcher.py
      - depthloop/io/atomic.py
      - depthloop/io/guards.py
      - depthloop/io/temporaries.py
      - depthloop/evaluation/method_panels.py
      - depthloop/pipeline/methods.py
    params:
      - evaluate
      - completion.timing_frames
      - guided.supervisions
    outs:
      - experiments/guided/metrics/evaluate_shifted.json:
          cache: false
      - experiments/guided/metrics/panels/evaluate_shifted:
          cache: false
    plots:
      - experiments/guided/metrics/hole_mae/evaluate_shifted.csv:
          cache: false
          template: bar_horizontal
          x: hole_mae_px
          y: method

  evaluate_guided_real:
    wdir: ../..
    cmd: >-
      python -m stages.evaluate_guided --prepared data/real --gen0 data/real
      --guided experiments/guided/models --confidence-table models/confidence.json
      --metrics experiments/guided/metrics/evaluate_real.json
      --plot experiments/guided/metrics/hole_mae/evaluate_real.csv
      --panels experiments/guided/metrics/panels/evaluate_real --group-by-city
    deps:
      - data/real
      - experiments/guided/models
      - models/confidence.json
      - stages/evaluate_guided.py
      - depthloop/accuracy.py
      - depthloop/fill/classical.py
      - depthloop/data/dataset.py
      - depthloop/data/hiding.py
      - depthloop/errors.py
      - depthloop/evaluation/metrics.py
      - depthloop/evaluation/timing.py
      - depthloop/fill/candidates.py
      - depthloop/fill/confidence.py
      - depthloop/fill/filler.py
      - depthloop/fill/algorithm1.py
      - depthloop/fill/inference.py
      - depthloop/fill/level.py
      - depthloop/fill/runtime.py
      - depthloop/fill/stereo.py
      - depthloop/io/cityscapes.py
      - depthloop/io/panels.py
      - depthloop/learned/encoding.py
      - depthloop/learned/filler.py
      - depthloop/learned/gated.py
      - depthloop/learned/guided.py
      - depthloop/network/checkpoint.py
      - depthloop/network/encodings.py
      - depthloop/network/export.py
      - depthloop/network/summed_skips.py
      - depthloop/network/unet.py
      - depthloop/params.py
      - depthloop/pipeline/evaluate.py
      - depthloop/pipeline/scoring.py
      - depthloop/stereo/holes.py
      - depthloop/stereo/matcher.py
      - depthloop/io/atomic.py
      - depthloop/io/guards.py
      - depthloop/io/temporaries.py
      - depthloop/evaluation/method_panels.py
      - depthloop/pipeline/methods.py
    params:
      - evaluate
      - completion.timing_frames
      - guided.supervisions
    outs:
      - experiments/guided/metrics/evaluate_real.json:
          cache: false
      - experiments/guided/metrics/panels/evaluate_real:
          cache: false
    plots:
      - experiments/guided/metrics/hole_mae/evaluate_real.csv:
          cache: false
          template: bar_horizontal
          x: hole_mae_px
          y: method
