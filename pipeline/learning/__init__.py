"""The CNNs, the masked loss, augmentation, the training loop and the model file and export."""
