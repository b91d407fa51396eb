"""Deployment: a trained policy driving a robot at its control rate (`touchwild deploy`, docs/deploy.md)."""
