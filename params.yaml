# One section per stage; dvc.yaml tracks the keys one by one, so editing a key reruns only
# the stages that read it. Every value says why it has that value.

data:
  source: synthetic  # synthetic: the embedded stereo dataset from `synthesize`; cityscapes: data.root
  root: data/synthetic  # a Cityscapes root (leftImg8bit/, disparity/, camera/) when source is cityscapes
  splits: [train, val, test]  # Cityscapes' own split names; metrics use test, early stopping val

synthesize:
  width: 480  # native resolution of the embedded dataset: 2:1 like Cityscapes' 2048x1024
  height: 240
  seed: 0  # every frame's scene derives from it: same seed, same bytes
  # the paper's loop learns from these: Table 2 at the fidelity the paper measures (fewer train
  # frames or epochs lower its accuracy at every k); the test split holds the scores
  frames: {train: 200, val: 50, test: 50}
  workers: 2  # rendering processes; output does not depend on it
  baseline_m: 0.209  # Cityscapes' stereo baseline (the paper's "22 cm" is a rounding)
  fx_px: 530.16  # Cityscapes' 2262 px focal length scaled to 480 px width
  max_disparity: 64  # SGBM search range: a multiple of 16 covering the nearest cars (~50 px)
  block_size: 5  # SGBM window: small enough for thin poles, large enough for texture

prepare:
  width: 240  # model resolution: the paper's is 480x320, 4x the pixels of every training step
  height: 160
  resize: nearest  # nearest | linear (mask-aware); nearest never invents values
  panels: 3  # RGB | measured | ground-truth PNGs to look at

loop:
  # k -> the generation its model trains on. Keys are quoted strings: DVC's foreach names the
  # stages train@1 ... train@5 after them (integer keys make no stages at all).
  iterations:
    "1": {prev: 0}
    "2": {prev: 1}
    "3": {prev: 2}
    "4": {prev: 3}
    "5": {prev: 4}
  final: 5  # K, the generation the completion network learns; must be the last key above

train:
  epochs: 8  # the validation accuracy still rises at 6; 8 reaches the paper's shape of Table 2
  batch_size: 8  # fits 2 CPU cores; BatchNorm is stable from 8
  lr: 0.001  # Adam's default, as the paper trains with Adam
  base_width: 8  # channels of the first level, doubling per level; 16 costs far more CPU time
  depth: 4  # 4 down / 4 up levels, the U-Net of the paper
  loss: image  # image: MSE over every pixel, 0 = hole included (the paper); masked: valid pixels only
  target_scale: 32.0  # disparity px / 32 puts targets near [0, 2], where MSE trains well
  seed: 0  # weights and shuffling; same seed, same model on CPU
  num_workers: 1  # DataLoader processes reading frames from disk
  nproc: 1  # > 1 launches torchrun with that many data-parallel processes
  device: auto  # auto: CUDA when present, else CPU

predict:
  batch_size: 16  # inference only: larger batches amortise Python overhead
  workers: 1  # processes sharding predict and fill by frame; output does not depend on it

completion:
  use_rgb: false  # the paper's completion net sees the disparity map (and its mask) only
  # generation_k: the paper's target (generation K, holes hold the loop's predictions);
  # hidden_measurements: self-supervised, learns measured pixels hidden under real hole shapes
  target: generation_k
  base_width: 16  # base 8 runs faster but learns generation K far less well (docs/history.md)
  depth: 4
  separable: true  # depthwise-separable convs: far fewer FLOPs, the paper's ms/frame needs them
  epochs: 10  # its input already holds the measured half: fewer epochs than the loop's need
  batch_size: 8
  lr: 0.001
  seed: 0
  # test frames timed for ms/frame (completion against predict+fill, and every method of the
  # evaluate stages), after 3 untimed calls: a median, which no score depends on
  timing_frames: 6

guided:
  # read only by the learned family's pipeline, experiments/guided/dvc.yaml.
  # name -> supervision; each makes a stage train_guided@name and
  # experiments/guided/models/name.pt.
  # ground_truth needs the embedded data's exact disparity: on Cityscapes keep self only.
  supervisions:
    gt: ground_truth
    self: hidden_measurements
  # the one depthloop fill --method guided fills with
  default: gt
  # 16 doubles the ms/frame and gains almost nothing; 6 loses accuracy (docs/history.md)
  base_width: 8
  depth: 4  # 4 down / 4 up: a receptive field wide enough for the 40 px left-border band
  separable: true  # depthwise-separable convs: the paper's ms/frame at 480x320 needs them
  # more epochs lower the validation hole MAE a little and fit the Laplace scale better, at
  # the learned pipeline's time (the runs of each are in docs/history.md)
  epochs: 6
  batch_size: 8
  lr: 0.003  # higher than the paper's networks: the residual starts near the right answer
  photometric_weight: 1.0  # hidden_measurements only: the warped right view on the true holes
  # the fill is a per-pixel mixture of classical fills plus a residual bounded to this share of
  # their spread at the pixel (0: a pure choice among classical fills)
  residual_fraction: 0.25
  # true: train on the domain-randomised scenes (synthesize_randomised) beside the street
  # frames. false: the mix cost more on the street sets than it bought on the real frames,
  # and neither beats the default there (docs/history.md)
  use_randomised: false
  seed: 0

shifted:
  # A test set no model trains on: the same renderer with another camera and resolution,
  # rendered by synthesize_shifted and scored (at its native size) into evaluate_shifted.json.
  width: 640
  height: 320
  fx_px: 1060.32  # twice the embedded focal length: disparities twice as large
  max_disparity: 128  # the wider search range, and its wider left-border band
  seed: 1
  # enough frames for a second camera's ranking of the methods; more lengthen evaluate_shifted
  frames: {test: 20}

real:
  # Real stereo pairs with ground truth from installed packages (depthloop/data/real_frames.py),
  # measured by the same SGBM code at their own resolution and scored by evaluate_real. A test
  # set: no model trains or early-stops on them, and no value in this file is tuned on them.
  frames: [motorcycle, motorcycle_mirrored]
  # every frame measured by each matcher (depthloop/stereo/matcher.py), a group each in
  # evaluate_real: the project SGBM (5 paths, 5 px, texture test), OpenCV block matching with a
  # 15 px window and SGBM's 8-path mode with a 9 px window, so that no result rests on the holes
  # of the matcher the stereo fills match the band again with
  matchers: [sgbm, bm15, sgbm_hh9]

randomised:
  # A domain-randomised training set (FlyingThings3D-like, synthesize_randomised): random objects
  # in front of a far slanted plane, real-photo textures, a new focal length and baseline per
  # frame, measured by the same SGBM code, for fillers that must transfer beyond our streets.
  width: 240  # prepare's model resolution: these frames batch with the prepared street frames
  height: 160
  seed: 2  # every frame's rig and scene derive from it (synthesize and shifted use 0 and 1)
  # val only: calibrate_confidence fits on it, and no default stage trains on these scenes
  # (guided.use_randomised is false); with use_randomised: true add train: 200 (the street
  # set's size)
  frames: {val: 40}
  workers: 2  # rendering processes; output does not depend on it
  fx_px: [120.0, 480.0]  # focal length per frame: fields of view from 90 to 28 degrees at 240 px
  baseline_m: [0.05, 0.5]  # baseline per frame; the scene is laid out in disparity, so any rig works
  nearest_disparity_px: [8.0, 64.0]  # the nearest object's disparity: SGBM ranges 16 to 80 px
  background_disparity_px: [1.0, 6.0]  # the far plane's disparity at the image centre
  objects: [3, 8]  # objects per frame at several depths, hiding each other
  plain_probability: 0.2  # share of plain-colour object surfaces: SGBM's textureless holes
  search_margin_px: 2.0  # SGBM range: smallest multiple of 16 >= the frame's max disparity + this
  block_size: 5  # the street sets' SGBM window

confidence:
  # The classical fills' expected |error| per filled pixel (depthloop/fill/confidence.py), a
  # table fitted by calibrate_confidence on frames with ground truth that no model trains on:
  # the randomised set's val split (guided.use_randomised is false; the fills learn nothing).
  split: val
  # distance to the nearest measurement: doubling bins, most hole pixels lie near one
  distance_edges_px: [1.5, 2.5, 4.5, 8.5, 16.5, 32.5, 64.5]
  # gap between the row's measured neighbours: doubling from SGBM's sub-pixel noise to the
  # deepest jumps of a 64 px search range
  gap_edges_px: [0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0]
  # spread of the classical fills at the pixel (largest minus smallest candidate): the same
  # doubling bins. Two-sided pixels are binned by (gap, spread), one-sided by (distance,
  # spread): on held-out randomised frames this ranked the default's errors better than
  # (distance, gap) alone (docs/history.md)
  spread_edges_px: [0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0]
  min_bin_pixels: 200  # a bin's mean over fewer pixels is noise: its distance row's mean then

evaluate:
  donor_offset: 1  # hidden-mask protocol: frame i borrows the hole pattern of frame i + offset
  panel_frame: 0  # index of the test frame drawn for every method

