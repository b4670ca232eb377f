"""The dataset contract between extract and train/evaluate (HDF5 schema, writer, validating reader) and its
preview figure."""
