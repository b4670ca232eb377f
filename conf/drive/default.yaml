families: [sparse, dense, unknown]
seeds: 10
