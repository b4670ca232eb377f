loss: bce                 # bce | mse (the thesis)
lr: 0.001                 # the peak: cosine starts here
lr_schedule: cosine       # constant | cosine (per batch, from lr down to 0 at the last step)
batch_size: 64
epochs: 40
steps_per_epoch: 300
eval_batch_size: 512      # validation forward passes, no gradients
device: auto              # auto (CUDA when present) | cpu | cuda
threads: 2                # torch CPU threads
select_on: val_loss       # val_loss | val_auc; the test split is never used
max_dataset_mib: 4096     # images are held in memory; a larger dataset is refused with this limit named
augment:
  flip: true              # left-right, with the range axis of labels and mask reversed
  color_gain: 0.15        # per-channel gain drawn from 1 +- color_gain
  noise_std: 4.0          # Gaussian pixel noise, 0..255 units
lr_range_test: false      # Smith 2018 range test before training -> reports/train/lr_range.{csv,png}
lr_range:
  min_lr: 1.0e-6
  max_lr: 0.1
  steps: 150
