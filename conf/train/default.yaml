loss: bce                 # bce | mse (the thesis)
lr: 0.0002
batch_size: 64
epochs: 12
steps_per_epoch: 300
device: auto              # auto | cpu | cuda
threads: 2
select_on: val_loss       # val_loss | val_auc
augment:
  flip: true
  color_gain: 0.15
  noise_std: 4.0
lr_range_test: false
