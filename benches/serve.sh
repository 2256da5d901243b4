#!/usr/bin/env bash
# lfm-serve against nginx on 127.0.0.1, serving the same folder: whole-file
# GETs and 64 KiB ranges at 1 and 100 connections (wrk), the two servers
# alternating second by second, then lfm-serve's resident memory with 1,000
# concurrent throttled streams. Prints a markdown table with ratios from
# this one run, each with a 95 % interval from the paired runs' spread.
#
#   benches/serve.sh [DIR] [SECONDS]    (default: demo 10; needs wrk, nginx)
#
# Not a test: numbers depend on the machine. Client and servers share the
# cores, so compare the ratio column, not the absolute figures.
set -euo pipefail
cd "$(dirname "$0")/.."
DIR=$(realpath "${1:-demo}")
SECS=${2:-10}
ARCHIVE=$(cd "$DIR" && ls -1 *.lfm | head -1)
[ -n "$ARCHIVE" ] || { echo "no .lfm archive in $DIR" >&2; exit 1; }
command -v wrk >/dev/null || { echo "wrk not installed (apt-get install wrk)" >&2; exit 1; }
NGINX=$(command -v nginx || echo /usr/sbin/nginx)
[ -x "$NGINX" ] || { echo "nginx not installed (apt-get install nginx-light)" >&2; exit 1; }
cargo build --release --quiet --bin lfm-serve
ulimit -n 65536 2>/dev/null || ulimit -n 4096 || true

WORK=$(mktemp -d)
trap 'kill $LFM_PID $NGINX_PID 2>/dev/null || true; rm -rf "$WORK"' EXIT
LFM_PORT=18181
NGINX_PORT=18182
RUST_LOG=warn target/release/lfm-serve "$DIR" --addr 127.0.0.1:$LFM_PORT >/dev/null 2>&1 &
LFM_PID=$!
# nginx as we would deploy it for archives: sendfile, one worker per core.
cat > "$WORK/nginx.conf" <<EOF
daemon off;
worker_processes auto;
pid $WORK/nginx.pid;
error_log $WORK/error.log;
events { worker_connections 4096; }
http {
  access_log off;
  sendfile on;
  tcp_nopush on;
  client_body_temp_path $WORK/body;
  proxy_temp_path $WORK/proxy;
  fastcgi_temp_path $WORK/fastcgi;
  uwsgi_temp_path $WORK/uwsgi;
  scgi_temp_path $WORK/scgi;
  types { application/vnd.lfm lfm; }
  server {
    listen 127.0.0.1:$NGINX_PORT;
    location /archives/ { alias $DIR/; }
  }
}
EOF
# Workers run as the invoking user when started unprivileged; as root they
# would drop to nobody, so keep the master's user.
if [ "$(id -u)" -eq 0 ]; then sed -i '1i user root;' "$WORK/nginx.conf"; fi
"$NGINX" -p "$WORK" -e "$WORK/error.log" -c "$WORK/nginx.conf" &
NGINX_PID=$!
for _ in $(seq 1 50); do
  curl -fsS -o /dev/null "http://127.0.0.1:$LFM_PORT/healthz" 2>/dev/null \
    && curl -fsS -o /dev/null -r 0-0 "http://127.0.0.1:$NGINX_PORT/archives/$ARCHIVE" 2>/dev/null && break
  sleep 0.2
done

# wrk prints "Requests/sec: N" and "Transfer/sec: N{KB,MB,GB}".
run() { # port conns extra-args...
  local port=$1 conns=$2; shift 2
  local threads=$(( conns < 2 ? 1 : 2 ))
  ${CLIENT_CPU:+taskset -c $CLIENT_CPU} wrk -t$threads -c$conns -d${SECS}s "$@" "http://127.0.0.1:$port/archives/$ARCHIVE" 2>/dev/null \
    | awk '/Requests\/sec/ {r=$2} /Transfer\/sec/ {t=$2;
        if (t ~ /GB$/) m=t*1024; else if (t ~ /MB$/) m=t*1; else if (t ~ /KB$/) m=t/1024; else m=t/1048576}
        END {printf "%.1f %.1f\n", r, m}'
}

# The machine's speed drifts by tens of percent within a minute (a shared
# VM), so each row alternates the two servers in one-second runs, SECS of
# each, and compares their means: a slow minute then costs both alike.
pair() { # "lfm-req lfm-MB nginx-req nginx-MB ratio lo hi" for one row; args: conns extra-args...
  local c=$1; shift
  local out="" i
  for i in $(seq 1 "$SECS"); do
    out+="$(SECS=1 run $LFM_PORT "$c" "$@") $(SECS=1 run $NGINX_PORT "$c" "$@")"$'\n'
  done
  # lo..hi: a 95 % interval for the ratio, from the spread of the ratios of
  # the paired one-second runs (Student's t with n - 1 degrees of freedom).
  awk 'NF == 4 && $3 > 0 {a += $1; b += $2; c += $3; d += $4; n++; r[n] = $1 / $3; s += r[n]}
    END {
      split("12.71 4.30 3.18 2.78 2.57 2.45 2.36 2.31 2.26 2.23 2.20 2.18 2.16 2.14 2.13 2.12 2.11 2.10 2.09 2.09", t, " ")
      m = s / n; v = 0; for (i = 1; i <= n; i++) v += (r[i] - m) ^ 2
      h = n > 1 ? (n - 1 <= 20 ? t[n - 1] : 2.0) * sqrt(v / (n - 1) / n) : 0
      printf "%.1f %.1f %.1f %.1f %.2f %.2f %.2f\n", a / n, b / n, c / n, d / n, a / c, m - h, m + h
    }' <<<"$out"
}

SIZE=$(stat -c %s "$DIR/$ARCHIVE")
echo "## lfm-serve vs nginx, $ARCHIVE ($SIZE bytes), ${SECS} s of each per row in alternating 1 s runs, $(nproc) cores"
echo
echo "| request | connections | lfm-serve req/s | nginx req/s | lfm-serve MB/s | nginx MB/s | ratio | 95 % interval |"
echo "|---|---:|---:|---:|---:|---:|---:|---:|"
for kind in whole range; do
  for c in 1 100; do
    if [ $kind = whole ]; then args=(); else args=(-H "Range: bytes=65536-131071"); fi
    read -r lr lm nr nm ratio lo hi <<<"$(pair $c "${args[@]}")"
    label=$([ $kind = whole ] && echo "whole file" || echo "64 KiB range")
    echo "| $label | $c | $lr | $nr | $lm | $nm | $ratio | $lo–$hi |"
  done
done

# One connection is latency-bound, and the kernel decides whether client
# and server share a core (each request is then a direct switch) or wake
# each other across cores (each request then waits for an idle core to
# wake): a server that lands in the other state than nginx's shows a ratio
# that says where the scheduler put it. The same row with the placement
# fixed, both ways, shows what the server itself costs.
if command -v taskset >/dev/null && [ "$(nproc)" -ge 2 ]; then
  pin() { # cpu-list pid...: every thread of each process and its children
    local cpus=$1; shift
    for p in "$@"; do
      taskset -a -p -c "$cpus" "$p" >/dev/null
      for q in $(pgrep -P "$p"); do taskset -a -p -c "$cpus" "$q" >/dev/null; done
    done
  }
  for place in "one core:0" "separate cores:1"; do
    label=${place%%:*}; cpu=${place##*:}
    pin "$cpu" $LFM_PID $NGINX_PID
    read -r lr lm nr nm ratio lo hi <<<"$(CLIENT_CPU=0 pair 1 -H "Range: bytes=65536-131071")"
    echo "| 64 KiB range, client and server on $label | 1 | $lr | $nr | $lm | $nm | $ratio | $lo–$hi |"
  done
  pin "0-$(( $(nproc) - 1 ))" $LFM_PID $NGINX_PID
fi

# 1,000 throttled streams at 16 KiB/s each, held open for SECS seconds.
rss() { awk '/VmRSS/ {print $2}' "/proc/$1/status"; }
IDLE=$(rss $LFM_PID)
NAME=${ARCHIVE%.lfm}
timeout $((SECS + 5)) wrk -t2 -c1000 -d${SECS}s --timeout 60s \
  "http://127.0.0.1:$LFM_PORT/api/archives/$NAME/stream?rate=16384" >/dev/null 2>&1 &
WRK=$!
PEAK=0
OPEN=0
for _ in $(seq 1 $((SECS * 4))); do
  r=$(rss $LFM_PID); [ "$r" -gt "$PEAK" ] && PEAK=$r
  f=$(ls /proc/$LFM_PID/fd | wc -l); [ "$f" -gt "$OPEN" ] && OPEN=$f
  sleep 0.25
done
wait $WRK 2>/dev/null || true
sleep 1
AFTER=$(rss $LFM_PID)
echo
echo "lfm-serve resident memory: idle $((IDLE / 1024)) MiB; peak with 1,000 throttled streams (16 KiB/s each) $((PEAK / 1024)) MiB, at most $OPEN descriptors open; after they closed $((AFTER / 1024)) MiB"
