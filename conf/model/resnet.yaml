# A small residual network with batch norm (He et al. 2016, basic blocks): a 3x3 stride-2 conv stem, then
# one stage per entry of stage_channels, each opening with a stride-2 block, so 80x64 ends at 5x4 cells.
# The map is averaged onto head_grid (rows, columns) and a linear head gives the P x R logits: the grid
# keeps left from right and near from far (global pooling would not), and is the same at any resolution.
# Sized for 2 CPU threads: a training step 1.2-1.5x lenet's, 0.9 ms a frame exported on one thread
# (`bench/train --model lenet --model resnet` measures both side by side).
name: resnet
stem_channels: 16
stage_channels: [16, 32, 64]
blocks_per_stage: 2       # residual blocks per stage (the first strided): 2 x 3 blocks, 13 convolutions
block: basic              # basic (two 3x3 convs) | separable (depthwise 3x3 + pointwise 1x1, MobileNet)
head_grid: [4, 5]         # rows x columns the feature map is averaged onto (80x64 gives 4 x 5 exactly)
dense_units: []           # hidden dense layers before the output layer; none: linear on the grid's features
dropout: 0.2              # on the inputs of every dense layer
