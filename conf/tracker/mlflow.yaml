# Every command's run is also logged to MLflow (pip install "jaxnav[mlflow]"; docs/runs.md):
# a parent run per command, a child run per grid point. uri null: a SQLite store in
# outputs/mlflow/ beside the run directories, no server; tracker.uri=http://HOST:5000 for a
# team's server.
kind: mlflow
uri: null
experiment: jaxnav
