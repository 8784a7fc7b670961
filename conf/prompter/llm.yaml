# The seed's Figure 3.2 (extended prompt) and 3.3 (entities) asked of an OpenAI-compatible chat endpoint
name: llm
base_url: https://generativelanguage.googleapis.com/v1beta/openai  # Gemini's; any .../v1 of vLLM, Ollama, OpenAI
model: gemini-2.5-flash    # the seed's
api_key_env: GEMINI_API_KEY  # the environment variable holding the key (null: send none, e.g. a local server)
timeout_s: 120.0
images: 1                  # initial scenes sent with Figure 3.2 (the seed: the reference image alone)
