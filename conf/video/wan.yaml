# video=wan: Wan2.2 image-to-video (diffusers WanImageToVideoPipeline), the seed's video model
name: wan
model: Wan-AI/Wan2.2-I2V-A14B-Diffusers  # hub id (already in the local HF cache: 'hf download <id>') or a folder
device: auto          # auto: cuda if there is one, else cpu
dtype: auto           # auto: bfloat16 on cuda, float32 on cpu (the VAE always in float32)
cpu_offload: false    # only the running component on the GPU (slower, far less memory)
num_frames: 81        # 4k + 1; five seconds at 16 fps
fps: 16
steps: 40             # Wan2.2 I2V-A14B's default
guidance: 3.5         # the high-noise expert's (Wan2.2's default)
guidance_2: null      # the low-noise expert's; null: the same
negative_prompt: "色调艳丽，过曝，静态，细节模糊不清，字幕，风格，作品，画作，画面，静止，整体发灰，最差质量，低质量，JPEG压缩残留，丑陋的，残缺的，多余的手指，画得不好的手部，画得不好的脸部，畸形的，毁容的，形态畸形的肢体，手指融合，静止不动的画面，杂乱的背景，三条腿，背景人很多，倒着走"  # Wan's default (its sample_neg_prompt), as in the seed
max_area: 399360      # 480P (832 x 480), the seed's; a larger capture is generated smaller and resized back
