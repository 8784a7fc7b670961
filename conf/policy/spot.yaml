# SPOT (NVlabs/object_centric_diffusion): diffusion over the grasped object's relative SE(3) pose.
name: spot
horizon: 4                  # predicted future keyframe poses; the first is executed, then re-plan
n_obs_steps: 1
encoder_dims: [64, 64]      # MLP pose encoder (ReLU)
down_dims: [128, 256, 384]  # 1-D conditional U-Net (FiLM)
blocks_per_level: 2         # residual blocks per U-Net level (and in the middle): Diffusion Policy 2, SPOT 1 (stack 2/40 against 17/40)
kernel_size: 5
diffusion_step_embed_dim: 128
num_train_timesteps: 100    # DDPM for training
beta_schedule: squaredcos_cap_v2
prediction_type: sample     # the network predicts the clean action sequence
clip_sample: true
num_inference_steps: 10     # DDIM at run time
lr: 1.0e-4                  # AdamW
betas: [0.95, 0.999]
weight_decay: 1.0e-6
batch_size: 48              # of ~100-170 samples a task: about the final loss of 128 (stack: 0.0524 against 0.0516) in 0.57 of the time (103 s against 180 s, idle)
warmup_steps: 500           # cosine schedule with warm-up
train_steps: 1000           # ~1.7 min on one CPU core at batch 48 (SPOT trains far longer on a GPU)
ema_power: 0.75             # EMA with warm-up, used for inference
ema_max: 0.9999
progress_weight: 0.1        # loss = MSE(t) + MSE(q) + w * BCE(progress)
progress_lr_scale: 20.0     # progress head's lr = lr x this (ours, not SPOT's: a short CPU budget)
aug_rot_deg: 5.0            # pose noise on the observation
aug_trans: 0.001
seed: 0
device: cpu
num_threads: 1              # torch threads for rollouts (more oversubscribe 2 cores; 0: leave as is)
train_threads: 0            # torch threads for training (0: num_threads); 2 on an idle 2-core machine: 1.5x, beside a busy process: 2x slower
progress_bar: true
