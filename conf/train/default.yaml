loss: bce                 # bce | mse (the thesis)
lr: 0.001                 # the peak: cosine starts here
lr_schedule: cosine       # constant | cosine (per batch, from lr down to 0 at the last step)
batch_size: 64
epochs: 30                # as good on 720 validation loops as 40, in 3/4 of the time; 20 drives small obstacles
                          # worse (docs/performance.md)
steps_per_epoch: 300
eval_batch_size: 128      # validation forward passes, no gradients: 128 runs 1.5x the rate of 512 on CPU (the
                          # activations stay in cache; docs/performance.md)
precision: fp32           # fp32 | bf16 | auto (bf16 where the device computes it natively: AMX / AVX-512
                          # BF16 CPUs, CUDA from Ampere): the forward passes' autocast type. bf16 trains
                          # 1.3x faster here but closed fewer small-obstacle validation loops (performance.md)
seed: null                # the weights' start, batch draws and augmentation; null: the top-level seed, which
                          # also draws the worlds (a sweep of train.seed retrains on the same bags)
device: auto              # auto (CUDA when present) | cpu | cuda
threads: 2                # torch CPU threads
select_on: val_auc        # val_auc (mean cell AUC on new worlds and the validation family) | val_loss; never test
validate_from: 0.5        # share of the epochs before the first validation pass (the last epoch always has one):
                          # 0.5 validates the second half; with the cosine schedule no training measured kept an
                          # earlier epoch, and the same model was kept in 69 s less (performance.md); 0: every epoch
max_dataset_mib: 4096     # images up to this size are held in memory; a larger dataset streams (or is refused)
stream: auto              # auto: stream from the file only above max_dataset_mib | always | never (refuse above it)
shuffle_buffer_chunks: 16 # streaming: chunks (extract.chunk_frames each) in memory to draw batches from
augment:                  # per frame, drawn anew each batch; 0 (false) turns a part off (pipeline/learning/augment.py)
  flip: true              # left-right, with the range axis of labels and mask reversed
  hue_deg: 180.0          # hue rotation about the grey axis drawn from +- hue_deg: obstacles of any colour
  color_gain: 0.15        # per-channel gain drawn from 1 +- color_gain
  channel_mix: 0.05       # each channel takes up to +- this share of each other: a small hue/white-balance shift
  contrast: 0.2           # scale about the frame's mean grey, drawn from 1 +- contrast
  brightness: 15.0        # offset drawn from +- brightness, 0..255 units
  blur: 0.5               # blend toward a 3x3 binomial blur (defocus, motion), weight drawn from [0, blur]
  noise_std: 4.0          # Gaussian pixel noise, 0..255 units
  # Geometric, labels unchanged: 2 columns are 1.5 deg, an eighth of a range (11.6 deg); 1 row is 0.75 deg
  # of tilt, 13 cm on the floor 3 m ahead, under the grid's 0.2 m spacing (augment.py says more).
  shift_x_px: 2.0         # horizontal translation drawn from +- shift_x_px pixels
  shift_y_px: 1.0         # vertical translation drawn from +- shift_y_px pixels
  scale: 0.05             # zoom about the centre drawn from 1 +- scale
lr_range_test: false      # Smith 2018 range test before training -> reports/train/lr_range.{csv,png}
lr_range:
  min_lr: 1.0e-6
  max_lr: 0.1
  steps: 150
