"""The drive stage's pieces: prototype tests and the drive videos."""
