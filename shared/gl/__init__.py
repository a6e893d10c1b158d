"""GL plumbing: one context per process, the cached shader loader, texture upload, targets."""
