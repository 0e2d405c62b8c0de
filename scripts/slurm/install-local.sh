#!/usr/bin/env bash
# Debian's Slurm and MUNGE for `make test-slurm`; the test starts (and stops) its own daemons
# with their own configuration, so nothing is enabled or started here.
set -euo pipefail
needed=()
for program in slurmctld slurmd sbatch srun sinfo munged mungekey; do
    command -v "$program" >/dev/null || needed+=("$program")
done
[ ${#needed[@]} -eq 0 ] && exit 0
echo "install-local: installing slurm-wlm and munge (missing: ${needed[*]})"
SUDO=""
[ "$(id -u)" -ne 0 ] && SUDO="sudo"
$SUDO apt-get update -q
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q --no-install-recommends slurm-wlm munge
