# A throw-away PostgreSQL server on 127.0.0.1 for the tests of `train.py sweep --storage postgresql://...`.
#
# Source it, then call the functions (nothing runs on `source`):
#
#     source ci/postgres.sh
#     start_postgres                     # installs postgresql from Debian if initdb is missing, starts a cluster
#     export LATHE_ENV_TEST_POSTGRES="$PG_URL"
#     make test
#     stop_postgres                      # stops the server and removes its folder
#
# The cluster lives in a new temporary folder owned by the `postgres` user (initdb refuses to run as root), listens
# on 127.0.0.1:$PG_PORT (default 54329) only, with its socket in /tmp; it has a database `optuna` owned by the
# user `optuna` (password `optuna`). fsync is off: the data are thrown away. The functions return non-zero on
# failure and never `exit`, so they are safe in the caller's `set -e` shell.

PG_PORT="${PG_PORT:-54329}"
PG_DIR=""
PG_URL=""

_pg_bindir() {
    # the newest Debian server binaries, else whatever initdb is on PATH
    local d
    d="$( (ls -d /usr/lib/postgresql/*/bin 2>/dev/null || true) | sort -V | tail -n 1)"
    if [ -n "$d" ] && [ -x "$d/initdb" ]; then
        echo "$d"
    elif command -v initdb >/dev/null 2>&1; then
        dirname "$(command -v initdb)"
    fi
}

_pg_as_owner() {
    # run a server command as the cluster's owner: `postgres` when we are root, else ourselves
    if [ "$(id -u)" = 0 ]; then
        runuser -u postgres -- "$@"
    else
        "$@"
    fi
}

start_postgres() {
    local bin
    bin="$(_pg_bindir)"
    if [ -z "$bin" ]; then
        echo "postgres.sh: initdb not found, installing postgresql from Debian" >&2
        local sudo=""
        [ "$(id -u)" = 0 ] || sudo="sudo"
        $sudo apt-get update -qq || return 1
        DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq postgresql >/dev/null || return 1
        bin="$(_pg_bindir)"
        [ -n "$bin" ] || { echo "postgres.sh: no initdb after installing postgresql" >&2; return 1; }
    fi
    if [ "$(id -u)" = 0 ] && ! id postgres >/dev/null 2>&1; then
        useradd --system --home-dir /var/lib/postgresql --shell /bin/bash postgres || return 1
    fi
    PG_DIR="$(mktemp -d /tmp/lathe_env_pg.XXXXXX)" || return 1
    if [ "$(id -u)" = 0 ]; then
        chown postgres: "$PG_DIR" || return 1
    fi
    _pg_as_owner "$bin/initdb" -D "$PG_DIR/data" -U postgres -A trust -E UTF8 --no-sync >"$PG_DIR/initdb.log" 2>&1 \
        || { cat "$PG_DIR/initdb.log" >&2; return 1; }
    _pg_as_owner "$bin/pg_ctl" -D "$PG_DIR/data" -l "$PG_DIR/server.log" -w -t 60 \
        -o "-h 127.0.0.1 -p $PG_PORT -k /tmp -c fsync=off -c max_connections=100" start >/dev/null \
        || { cat "$PG_DIR/server.log" >&2; return 1; }
    local psql=("$bin/psql" -X -q -v ON_ERROR_STOP=1 -h 127.0.0.1 -p "$PG_PORT" -U postgres -d postgres)
    [ -x "$bin/psql" ] || psql=(psql -X -q -v ON_ERROR_STOP=1 -h 127.0.0.1 -p "$PG_PORT" -U postgres -d postgres)
    "${psql[@]}" -c "CREATE USER optuna PASSWORD 'optuna'" -c "CREATE DATABASE optuna OWNER optuna" || return 1
    PG_URL="postgresql://optuna:optuna@127.0.0.1:$PG_PORT/optuna"
    export PG_URL PG_DIR
    echo "$PG_URL"
}

stop_postgres() {
    [ -n "$PG_DIR" ] && [ -d "$PG_DIR/data" ] || return 0
    local bin
    bin="$(_pg_bindir)"
    _pg_as_owner "$bin/pg_ctl" -D "$PG_DIR/data" -m fast -w stop >/dev/null || true
    rm -rf "$PG_DIR"
    PG_DIR=""
    PG_URL=""
}
