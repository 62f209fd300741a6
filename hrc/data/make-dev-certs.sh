#!/usr/bin/env bash
# Make a development certificate authority and one TLS certificate per cell identity.
#
#   deploy/make-dev-certs.sh [--group GID] DIR [IDENTITY...]
#
# Writes DIR/ca.pem (+ DIR/ca.key) and, per identity, two certificates with their keys:
#   DIR/<identity>.pem, .key         CN=<identity>, extendedKeyUsage clientAuth only: shown when the
#                                    node opens a link, together with its user name and password;
#   DIR/<identity>.server.pem, .key  CN=<identity>.server, serverAuth only: shown when the node
#                                    accepts a link (the router and the services listen).
# Two certificates because a Zenoh node that *accepts* a link knows the other side by certificate
# and user name together, while a node that *opens* a link knows the other side by certificate only
# (usrpwd is one-way): the access-control list binds "CN=X and user X" for the first and
# "CN=X.server" for the second, and TLS itself refuses a server certificate offered as a client one
# and the reverse, so a stolen password never stands in for the key (docs/DEPLOY.md, security).
# Ownership: everything belongs to the caller; keys are 0600 and DIR 0700 (right for `hrc up`,
# whose processes run as the caller). The containers run as uid/gid 10001 (deploy/Dockerfile), which
# cannot read such keys: `--group 10001` gives DIR and the identity keys to group 10001, mode 0750 and
# 0640 (the caller keeps owning and reading them; the CA key stays 0600). Changing a file's group to
# one the caller is not in needs root: run that under sudo, or add yourself to a group with GID 10001.
# Subject alternative names: DNS:<identity> (the compose service name), DNS:localhost, IP:127.0.0.1,
# plus HRC_CERT_SANS (comma-separated, e.g. "IP:192.168.10.5,DNS:cell-host") for hosts on a real
# network.
#
# DEVELOPMENT ONLY: the CA key sits next to the certificates and everything is valid for
# HRC_CERT_DAYS days (default 30). Never commit the output. For production, issue the same CNs from
# your own CA and keep its key offline (docs/DEPLOY.md).
set -euo pipefail

if [[ $# -lt 1 || "$1" == "-h" || "$1" == "--help" ]]; then
  sed -n '2,27p' "$0" | sed 's/^# \{0,1\}//'
  [[ $# -lt 1 ]] && exit 2 || exit 0
fi
group=""
if [[ "$1" == "--group" ]]; then
  [[ $# -ge 3 && "$2" =~ ^[0-9]+$ ]] || { echo "make-dev-certs: --group needs a numeric GID and DIR" >&2; exit 2; }
  group="$2"; shift 2
fi
command -v openssl >/dev/null || { echo "make-dev-certs: openssl is not installed" >&2; exit 2; }

out="$1"; shift
ids=("$@")
if [[ ${#ids[@]} -eq 0 ]]; then
  ids=(router sensor_gw controller safety_walls robot_gw recorder monitor operator)
fi
days="${HRC_CERT_DAYS:-30}"
umask 077
mkdir -p "$out"

# Every certificate is valid from HRC_CERT_BACKDATE_H hours (default 24) before now: a host whose clock
# is behind the CA's (a clock stepped back, a host not yet synchronised) still links; with notBefore
# = now, a clock stepped back by a second made every TLS handshake of the node fail.
backdate_h="${HRC_CERT_BACKDATE_H:-24}"
[[ "$backdate_h" =~ ^[0-9]+$ ]] || { echo "make-dev-certs: HRC_CERT_BACKDATE_H must be whole hours" >&2; exit 2; }
start="$(date -u -d "-$backdate_h hours" +%y%m%d%H%M%SZ)"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
: > "$work/index.txt"
openssl rand -hex 16 > "$work/serial"
cat > "$work/ca.cnf" <<CNF
[ ca ]
default_ca = dev
[ dev ]
database = $work/index.txt
new_certs_dir = $work
serial = $work/serial
default_md = sha256
policy = any
unique_subject = no
email_in_dn = no
[ any ]
commonName = supplied
[ ca_ext ]
basicConstraints = critical,CA:TRUE
keyUsage = critical,keyCertSign,cRLSign
CNF

if [[ ! -s "$out/ca.pem" || ! -s "$out/ca.key" ]]; then
  openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$out/ca.key" 2>/dev/null
  openssl req -new -key "$out/ca.key" -subj "/CN=hrc-dev-ca" -out "$work/ca.csr" 2>/dev/null
  openssl ca -batch -notext -selfsign -config "$work/ca.cnf" -keyfile "$out/ca.key" -in "$work/ca.csr" \
    -startdate "$start" -days "$days" -extensions ca_ext -out "$out/ca.pem" 2>/dev/null
fi

# issue NAME CN EKU: one key and certificate signed by the CA
issue() {
  local name="$1" cn="$2" eku="$3" ext
  ext="$work/$name.ext"
  printf '%s\n' "basicConstraints=critical,CA:FALSE" "keyUsage=critical,digitalSignature" \
    "extendedKeyUsage=$eku" "subjectAltName=$sans" > "$ext"
  rm -f "$out/$name.key"  # a fresh file gets umask 077: no group bits left from an earlier --group run
  openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$out/$name.key" 2>/dev/null
  openssl req -new -key "$out/$name.key" -subj "/CN=$cn" -out "$work/$name.csr" 2>/dev/null
  openssl ca -batch -notext -config "$work/ca.cnf" -cert "$out/ca.pem" -keyfile "$out/ca.key" \
    -in "$work/$name.csr" -startdate "$start" -days "$days" -extfile "$ext" -out "$out/$name.pem" 2>/dev/null
}

for id in "${ids[@]}"; do
  [[ "$id" =~ ^[A-Za-z0-9_-]+$ ]] || { echo "make-dev-certs: bad identity '$id'" >&2; exit 2; }
  sans="DNS:${id//_/-},DNS:localhost,IP:127.0.0.1"
  [[ -n "${HRC_CERT_SANS:-}" ]] && sans="$sans,$HRC_CERT_SANS"
  issue "$id" "$id" clientAuth
  issue "$id.server" "$id.server" serverAuth
done
chmod 644 "$out"/*.pem
if [[ -n "$group" ]]; then
  keys=()
  for id in "${ids[@]}"; do keys+=("$out/$id.key" "$out/$id.server.key"); done
  if ! chgrp "$group" "$out" "${keys[@]}" 2>/dev/null; then
    echo "make-dev-certs: cannot give $out and its keys to group $group (not root, and not in that" \
      "group): run 'sudo $0 --group $group $out' or 'sudo chgrp $group $out $out/*.key'" >&2
    exit 3
  fi
  chmod 750 "$out"
  chmod 640 "${keys[@]}"
  echo "make-dev-certs: $out and its identity keys readable by group $group (the CA key is not)"
fi
echo "make-dev-certs: CA and $((2 * ${#ids[@]})) certificates (a client and a server one per identity) in $out (development only)"
