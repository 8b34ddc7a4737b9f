#!/bin/sh
# Checks systemd/graspd.service: `RestartPreventExitStatus=` lists every robot-fault exit
# code of src/service/exit_code.rs (a fault waits for a person, never a restart into motion);
# with systemd-analyze, `verify` must be clean and `security` must rate the exposure at
# most 4.0 ("OK" or better).
#
# The unit names the installed binary /usr/local/bin/graspd; here it is replaced by the
# built one (BIN, default target/release/graspd) so `verify` can check it exists and runs.
# Exit 0: both pass; 1: a check failed; 77: systemd-analyze or the binary is missing
# (the automake "skipped" status).
set -eu
here=$(cd "$(dirname "$0")/.." && pwd)
bin=${BIN:-$here/target/release/graspd}
max=${MAX_EXPOSURE:-4.0}
# The fault codes, read from the source (`pub const SAFETY_STOP: u8 = 3;` ...).
prevented=$(sed -n 's/^RestartPreventExitStatus=//p' "$here/systemd/graspd.service")
for name in SAFETY_STOP DRIVER_ERROR DEADLINE_MISSES ROBOT_LOCKED; do
    code=$(sed -n "s/^pub const $name: u8 = \([0-9]*\);/\1/p" "$here/src/service/exit_code.rs")
    if [ -z "$code" ]; then
        echo "no $name in src/service/exit_code.rs" >&2
        exit 1
    fi
    case " $prevented " in
    *" $code "*) ;;
    *)
        echo "RestartPreventExitStatus=$prevented lacks $code ($name): the unit would restart into motion after a robot fault" >&2
        exit 1
        ;;
    esac
done
echo "restart: never after $prevented"

if ! command -v systemd-analyze >/dev/null 2>&1; then
    echo "skipped: no systemd-analyze" >&2
    exit 77
fi
if [ ! -x "$bin" ]; then
    echo "skipped: no binary at $bin (cargo build --release)" >&2
    exit 77
fi
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
sed "s#/usr/local/bin/graspd#$bin#g" "$here/systemd/graspd.service" >"$tmp/graspd.service"

status=0
if ! out=$(systemd-analyze verify "$tmp/graspd.service" 2>&1) || [ -n "$out" ]; then
    echo "systemd-analyze verify is not clean:" >&2
    echo "$out" >&2
    status=1
else
    echo "verify: clean"
fi

report=$(systemd-analyze security --offline=yes "$tmp/graspd.service" 2>&1) || true
exposure=$(echo "$report" | sed -n 's/.*Overall exposure level for graspd.service: \([0-9.]*\).*/\1/p')
if [ -z "$exposure" ]; then
    echo "systemd-analyze security gave no exposure level:" >&2
    echo "$report" >&2
    exit 1
fi
echo "security: exposure $exposure (at most $max)"
if ! awk -v e="$exposure" -v m="$max" 'BEGIN { exit !(e <= m) }'; then
    echo "$report" >&2
    status=1
fi
exit $status
