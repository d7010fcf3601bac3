# PPO hyperparameters for DelFly-PositionHold-v0, in rl-zoo3's format (keys are env ids;
# policy_kwargs is a Python expression string as rl-zoo3 reads it). train.py reads the same file.
DelFly-PositionHold-v0:
  n_envs: 16
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  normalize: true
  n_steps: 256
  batch_size: 1024
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-1.5)"
