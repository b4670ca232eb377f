# Intermediary goal, version 2 (thesis 4.5.3): threshold on the lower rows.
name: v2
rows: 8
threshold: 0.5
