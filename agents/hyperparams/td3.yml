# TD3 hyperparameters for DelFly-PositionHold-v0 (rl-zoo3 format).
DelFly-PositionHold-v0:
  n_envs: 4
  n_timesteps: !!float 2e5
  policy: 'MlpPolicy'
  normalize: true
  learning_rate: !!float 1e-3
  buffer_size: 300000
  batch_size: 256
  learning_starts: 5000
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  noise_type: 'normal'
  noise_std: 0.1
  policy_kwargs: "dict(net_arch=[128, 128])"
