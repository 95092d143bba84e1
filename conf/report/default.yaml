# Report stage settings (filled in by the report stage's issue).
