# A Ray cluster for sweeps, on machines you already have (Ray's on-premise "local" provider), with
# its tracking server on PostgreSQL behind MLflow's own authentication.  docs/sweep.md ("On a Ray
# cluster") is the operator's walk-through; in short:
#
#   1. Replace HEAD_IP, WORKER_IP_1, WORKER_IP_2 and YOUR_SSH_USER (ssh must already work from your
#      laptop to every machine with your own key, and YOUR_SSH_USER needs sudo on the head, to install
#      PostgreSQL).  Nothing secret belongs in this file.
#   2. The two MLflow passwords live in environment variables on your machine (from your password
#      manager): MLFLOW_ADMIN_PASSWORD and MLFLOW_SWEEP_PASSWORD.  Write them, owner-only, to a
#      directory outside the repository, which `ray up` copies to every node (file_mounts below):
#        (umask 077 && mkdir -p ~/.config/hashsarsa/cluster && cd ~/.config/hashsarsa/cluster &&
#         printf 'MLFLOW_AUTH_ADMIN_PASSWORD=%s\n' "$MLFLOW_ADMIN_PASSWORD" > admin.env &&
#         printf 'MLFLOW_TRACKING_USERNAME=sweep\nMLFLOW_TRACKING_PASSWORD=%s\n' "$MLFLOW_SWEEP_PASSWORD" > sweep.env)
#   3. ray up cluster.yaml        # PostgreSQL, the project, Ray, and mlflow server (basic-auth) on it
#   4. ray dashboard cluster.yaml # forwards the head's 127.0.0.1:8265 (dashboard, job API) to this machine
#      ssh -N -L 5000:HEAD_IP:5000 YOUR_SSH_USER@HEAD_IP     # the MLflow UI and API, at 127.0.0.1:5000
#   5. once: create the `sweep` user (docs/sweep.md), then
#      ray job submit --address http://127.0.0.1:8265 --working-dir . -- \
#          sweep run sweeps/quickstart.yaml --tracking-uri http://HEAD_IP:5000
#      sweep report quickstart --tracking-uri http://127.0.0.1:5000   # with MLFLOW_TRACKING_USERNAME/PASSWORD set
#   6. ray down cluster.yaml
#
# Ray's token (Ray 2.61 turns token authentication on for every cluster): `ray up` ships this
# machine's ~/.ray/auth_token (created on first use) to the head, which passes it to the workers, so
# `ray job submit` from this machine just works.  From any other machine, copy it, owner-only from the
# moment it exists (umask, then an atomic rename over any older copy):
#     (umask 077 && mkdir -p ~/.ray && ssh HEAD_IP ~/venv/bin/ray get-auth-token > ~/.ray/auth_token.new &&
#      mv ~/.ray/auth_token.new ~/.ray/auth_token)
# (or point RAY_AUTH_TOKEN_PATH at a copy).  The dashboard in a browser asks for the same token.
#
# mlflow server takes up to a minute before it answers; `sweep run` waits for it with a message.
# After `ray job stop`, Ray sends SIGTERM and waits RAY_JOB_STOP_WAIT_TIME_S (3 s by default, 30 s
# here) before SIGKILL: the driver needs that time to mark its runs KILLED.
#
# Binding.  mlflow server (5000) listens on the head's cluster-private address HEAD_IP, because the
# workers' actors log to it; it refuses every request without a user and password.  The Ray dashboard
# and job API (8265) listen on the head's 127.0.0.1 only: nothing on the cluster needs them, and you
# reach them through `ray dashboard` (an ssh tunnel).  Nothing binds 0.0.0.0.  PostgreSQL listens
# on its Unix socket (and Debian's default, localhost): the tracking server, running as YOUR_SSH_USER
# on the head, logs in as the database role of that name with no password (peer authentication).
# HEAD_IP must be on a private network (Ray's own ports, 6379 and the raylets', are open to it).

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
  # Outside the repository, owner-only (step 2 above): the actors log to the tracking server as
  # `sweep` (sweep.env, read by `ray start`, whose workers inherit it); the head's server reads the
  # admin's first password from admin.env.  rsync keeps the files' mode 600.
  "~/.hashsarsa-secrets": "~/.config/hashsarsa/cluster"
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

# The head: PostgreSQL from the distribution (its service runs as the `postgres` system user, never
# root), a database role for YOUR_SSH_USER, and two databases, the runs (mlflow) and MLflow's users
# (mlflow_auth).  Every command is safe to run again (`ray up` on a running cluster does).  To use an
# existing database server instead, leave out the PostgreSQL lines and change the two URIs below
# (docs/sweep.md, "An existing database").
head_setup_commands:
  - sudo DEBIAN_FRONTEND=noninteractive apt-get install -y -q postgresql
  - sudo systemctl enable --now postgresql
  - cd /tmp && (sudo -u postgres psql -tAc "SELECT 1 FROM pg_roles WHERE rolname = '$USER'" | grep -q 1 || sudo -u postgres createuser "$USER")
  - cd /tmp && for db in mlflow mlflow_auth; do sudo -u postgres psql -tAc "SELECT 1 FROM pg_database WHERE datname = '$db'" | grep -q 1 || sudo -u postgres createdb -O "$USER" "$db"; done
  - ~/venv/bin/pip install --quiet -e "$HOME/hashsarsa[postgres]"
  # MLflow's basic-auth settings: no secret in them (the user database is reached by peer authentication).
  # auth_cache_ttl_seconds: without it every request pays a scrypt check of its password, 9.0 s of
  # server CPU per trial instead of 1.0 s (benchmarks.logging_load); a changed or deleted password
  # then reaches the server's other workers within 60 s.
  - mkdir -p ~/mlflow && printf '[mlflow]\ndefault_permission = READ\ndatabase_uri = postgresql+psycopg2:///mlflow_auth\nadmin_username = admin\nauthorization_function = mlflow.server.auth:authenticate_request_basic_auth\nauth_cache_ttl_seconds = 60\n' > ~/mlflow/basic_auth.ini
  # The key that signs the auth app's forms (CSRF): made on the head, owner-only, and never leaves it.
  - test -s ~/mlflow/flask_secret || (umask 077 && ~/venv/bin/python -c 'import secrets; print(secrets.token_hex(32))' > ~/mlflow/flask_secret)

# The admin's password is for the head's server only.
worker_setup_commands:
  - rm -f ~/.hashsarsa-secrets/admin.env

# The head runs no trials (num-cpus 0), only Ray's control plane and the tracking server, whose
# database (PostgreSQL) and artifacts (served by it, --serve-artifacts) stay on the head; the
# workers log to it over HTTP as `sweep`.
head_start_ray_commands:
  - ~/venv/bin/ray stop
  - set -a && . ~/.hashsarsa-secrets/sweep.env && set +a && ulimit -n 65536 && RAY_JOB_STOP_WAIT_TIME_S=30 ~/venv/bin/ray start --head --port=6379 --num-cpus=0 --dashboard-host=127.0.0.1 --autoscaling-config=~/ray_bootstrap_config.yaml
  - mkdir -p ~/mlflow && (test -f ~/mlflow/server.pid && kill $(cat ~/mlflow/server.pid) 2>/dev/null; true)
  # `exec`: the pid file names the server, not the subshell of this && list.  uvicorn restarts a
  # worker that misses its 5-s health check, as one still importing MLflow on a busy head does.
  # MLflow's job runner (GenAI scoring jobs, seven processes) serves nothing a sweep uses.
  - set -a && . ~/.hashsarsa-secrets/admin.env && set +a && MLFLOW_AUTH_CONFIG_PATH=$HOME/mlflow/basic_auth.ini MLFLOW_FLASK_SERVER_SECRET_KEY=$(cat ~/mlflow/flask_secret) MLFLOW_SERVER_ENABLE_JOB_EXECUTION=false MLFLOW_DISABLE_TELEMETRY=true exec nohup ~/venv/bin/mlflow server --app-name basic-auth --host HEAD_IP --port 5000 --workers 4 --uvicorn-opts "--timeout-worker-healthcheck 120" --backend-store-uri postgresql+psycopg2:///mlflow --serve-artifacts --artifacts-destination $HOME/mlflow/artifacts > ~/mlflow/server.log 2>&1 & echo $! > ~/mlflow/server.pid

worker_start_ray_commands:
  - ~/venv/bin/ray stop
  - set -a && . ~/.hashsarsa-secrets/sweep.env && set +a && ulimit -n 65536 && ~/venv/bin/ray start --address=$RAY_HEAD_IP:6379
