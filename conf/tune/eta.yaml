# Optuna search space and study settings (filled in by the tune stage's issue).
