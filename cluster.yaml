# A Ray cluster for sweeps, on machines you already have (Ray's on-premise "local" provider).
#
#   1. Replace HEAD_IP, WORKER_IP_1, WORKER_IP_2 and YOUR_SSH_USER (ssh must already work
#      from your laptop to every machine with your own key; nothing secret belongs in this file).
#   2. ray up cluster.yaml                    # installs the project and starts Ray + mlflow server
#   3. ray job submit --address http://HEAD_IP:8265 --working-dir . -- \
#          sweep run sweeps/quickstart.yaml --tracking-uri http://HEAD_IP:5000
#   4. open http://HEAD_IP:5000 (the MLflow UI), or: sweep report quickstart --tracking-uri http://HEAD_IP:5000
#   5. ray down cluster.yaml
#
# Token authentication (Ray 2.61 turns it on for every cluster): `ray up` ships this machine's token,
# ~/.ray/auth_token (created on first use), to the head, which passes it to the workers.  So
# `ray job submit` from this machine just works.  From any other machine, copy the token first:
#     ssh HEAD_IP ~/venv/bin/ray get-auth-token > ~/.ray/auth_token && chmod 600 ~/.ray/auth_token
# (or point RAY_AUTH_TOKEN_PATH at a copy).  The dashboard in a browser asks for the same token.
#
# mlflow server takes up to a minute before it answers; `sweep run` waits
# for it with a message.  After `ray job stop`, Ray sends SIGTERM and waits RAY_JOB_STOP_WAIT_TIME_S
# (3 s by default, 30 s here) before SIGKILL: the driver needs that time to mark its runs KILLED.
#
# Binding: the Ray dashboard (job API, 8265) and mlflow server (5000) listen on the head's
# cluster-private address HEAD_IP, because the workers must reach the tracking server and you
# submit jobs to the dashboard.  Never use 0.0.0.0 on a machine with a public interface; if
# HEAD_IP is not private, bind both to 127.0.0.1 instead, keep the workers' traffic on a private
# network, and reach them through an ssh tunnel (ray dashboard cluster.yaml; ssh -L 5000:127.0.0.1:5000).

cluster_name: hashsarsa

provider:
  type: local
  head_ip: HEAD_IP
  worker_ips: [WORKER_IP_1, WORKER_IP_2]

# `ray up` ships ~/.ray/auth_token and sets RAY_AUTH_MODE on every node (see the top of this file).
auth_mode: token

auth:
  ssh_user: YOUR_SSH_USER
  # ssh_private_key: ~/.ssh/id_ed25519   # only if your ssh agent does not hold the key

# Static on-premise cluster: max_workers is the number of worker_ips, all of which are started.
max_workers: 2
upscaling_speed: 1.0
idle_timeout_minutes: 5

# The project itself (this directory) goes to every node; ray job submit --working-dir ships the
# current sweep files with each job.
file_mounts:
  "~/hashsarsa": "."
rsync_exclude:
  - "**/.git"
  - "**/__pycache__"
  - "mlflow.db*"
  - "mlruns"
  - "reports"

initialization_commands: []

# Python >= 3.11 must be on every machine.  The venv keeps the cluster's packages apart.
setup_commands:
  - test -d ~/venv || python3 -m venv ~/venv
  - ~/venv/bin/pip install --quiet --upgrade pip
  - ~/venv/bin/pip install --quiet -e ~/hashsarsa
  - grep -q 'venv/bin' ~/.bashrc || echo 'export PATH=$HOME/venv/bin:$PATH' >> ~/.bashrc

head_setup_commands: []
worker_setup_commands: []

# The head runs no trials (num-cpus 0), only Ray's control plane and the tracking server, whose
# SQLite database and artifacts stay on the head; workers log to it over HTTP.
head_start_ray_commands:
  - ~/venv/bin/ray stop
  - ulimit -n 65536; RAY_JOB_STOP_WAIT_TIME_S=30 ~/venv/bin/ray start --head --port=6379 --num-cpus=0 --dashboard-host=HEAD_IP --autoscaling-config=~/ray_bootstrap_config.yaml
  - mkdir -p ~/mlflow && (test -f ~/mlflow/server.pid && kill $(cat ~/mlflow/server.pid) 2>/dev/null; true)
  - nohup ~/venv/bin/mlflow server --host HEAD_IP --port 5000 --backend-store-uri sqlite:///$HOME/mlflow/mlflow.db --artifacts-destination $HOME/mlflow/artifacts > ~/mlflow/server.log 2>&1 & echo $! > ~/mlflow/server.pid

worker_start_ray_commands:
  - ~/venv/bin/ray stop
  - ulimit -n 65536; ~/venv/bin/ray start --address=$RAY_HEAD_IP:6379
