"""ROC AUC per cell with bootstrap intervals, and the evaluate stage's figures."""
