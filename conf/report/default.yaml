title: Self-supervised camera obstacle avoidance
