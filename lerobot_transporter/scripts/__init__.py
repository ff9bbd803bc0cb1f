"""Command-line entry points of lerobot-transporter."""
