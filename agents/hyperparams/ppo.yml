# PPO hyperparameters for DelFly-PositionHold-v0, in rl-zoo3's format (keys are env ids;
# policy_kwargs is a Python expression string as rl-zoo3 reads it). train.py reads the same file.
#
# Sized for throughput on a 2-core machine (python scripts/train_throughput.py prints the
# figures): the native vector env steps all its rows in one call, so its cost per env step
# falls as rows are added, and PPO's update costs per minibatch, so larger minibatches learn the
# same rollout in fewer, cheaper calls. 64 envs x 256 steps = 16,384 steps a rollout, learned in
# 4 minibatches of 4,096 for 10 epochs: ~25,000 env steps/s here against ~12,700 at the old
# 16 envs / 1,024 (128 envs or 5 epochs are faster still but learned less per second of
# wall-clock in the residual runs tried). torch's threads are set by train.py
# (--torch-threads, default the usable cores; 1 and 2 are within a few per cent at this size).
# 3 M steps are ~2 min at that rate; train.py's default speeds mix the paper's four tunnel
# speeds in the one vector env.
DelFly-PositionHold-v0:
  n_envs: 64
  n_timesteps: !!float 3e6
  policy: 'MlpPolicy'
  normalize: true
  n_steps: 256
  batch_size: 4096
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-1.5)"
