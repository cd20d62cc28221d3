"""vgai_agent: the decentralized controllers an agent runs, and the agent process."""
