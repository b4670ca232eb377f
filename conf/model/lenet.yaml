# LeNet-style CNN of thesis 4.3 / Fig. 10.
name: lenet
conv_channels: [32, 64, 64]
dense_units: [256]
dropout: 0.2
