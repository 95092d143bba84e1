# MLflow tracking. The default is an embedded SQLite store in the project root (works offline; MLflow 3
# refuses the plain ./mlruns file store). Any other store works the same: an MLflow server
# (tracking.uri=http://host:5000) or a database URL (postgresql://...).
uri: sqlite:///mlflow.db
experiment: lyapnav-${experiment_name}
# Each trained policy as an MLflow model (ONNX, loaded through mlflow.pyfunc by onnxruntime: no pickle):
# register (logged and registered as lyapnav-<algo>-<shaping>) | log (logged only) | none
model: register
