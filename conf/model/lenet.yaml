# LeNet-style CNN of thesis 4.3 / Fig. 10: conv-ReLU-maxpool blocks, one dense layer, P*R sigmoid outputs.
# Sized for 2 CPU threads: 20 x 300 batches of 64 in about 6 minutes (bench/train measures it);
# the first block runs at full resolution, so its channel count dominates the cost.
name: lenet
conv_channels: [8, 16, 32, 64]
kernel_size: 3
dense_units: [128]
dropout: 0.2
batch_norm: false         # conv-BN-ReLU blocks; the full-resolution norm makes a training step ~1.5x dearer on CPU
