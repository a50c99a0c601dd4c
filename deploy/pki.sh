#!/usr/bin/env bash
# The LMT keystore: certificates, governance and permissions for DDS Security (issue 14;
# deploy/README.md "DDS Security" has the layout and the threat model).
#
#   deploy/pki.sh init DIR [--days N] [--streams SIGN|ENCRYPT]
#   deploy/pki.sh add-operator DIR NAME --role operator|observer [--days N]
#   deploy/pki.sh add-daemon DIR NAME [--days N]
#   deploy/pki.sh revoke DIR NAME
#   deploy/pki.sh renew DIR [NAME...] [--days N] [--from UTC --until UTC] [--only cert|permissions]
#   deploy/pki.sh list DIR
#
# Two certificate authorities, never one: the identity CA signs identity certificates, the
# permissions CA signs the governance and the permissions documents. Cyclone 0.10 (issue #1546)
# accepts a permissions document signed by any certificate that chains to the permissions CA,
# so an identity issued by that CA could sign its own permissions; identities come only from
# the identity CA. Every identity gets an EC P-256 key, a certificate, and a permissions
# document (permissions.xml, signed: permissions.p7s) granting it least privilege: the topics it
# writes (publish) and every topic for reading (subscribe; the Bus creates every topic and DDS
# Security's topic check needs a grant). The certificate and its permissions share one validity
# period. Exit: 0 done, 1 failed, 2 bad usage.
set -euo pipefail

# Who writes what (idl/lmt.idl; the daemons' writers). Everyone may read every topic (so the
# plant reads OperatorCommand itself: its estop and re-arm, README.md "The drive's safety
# chain"); an identity not named here writes nothing (observer).
declare -A PUBLISH=(
  [plant]="AxisState MirrorState SimClock Event EventMark"
  [axis-controller]="AxisCommand ControllerStatus CommandAck Event EventMark AlarmState"
  [ephemeris]="TrackReference SkyReadout PointingModelState CommandAck Event EventMark"
  [mirror-controller]="MirrorCommand MirrorStatus CommandAck Event EventMark"
  [telemetry]="RecorderHealth Event EventMark"
  [weather]="Weather Event EventMark"
  # The bridges (web console, INDI driver) send operators' commands on their behalf: they must
  # authenticate their own users (the DDS side sees the bridge, not the person).
  [web]="OperatorCommand"
  [indi]="OperatorCommand"
)
# lmt-drive (the plant and both controllers in one process, issue 26) holds one participant
# configuration, so one identity: exactly the union of its parts' topics, nothing more.
DRIVE_PARTS=(plant axis-controller mirror-controller)
drive_publish=()
for part in "${DRIVE_PARTS[@]}"; do
  for t in ${PUBLISH[$part]}; do
    [[ " ${drive_publish[*]} " == *" $t "* ]] || drive_publish+=("$t")
  done
done
PUBLISH[drive]="${drive_publish[*]}"
unset drive_publish part t
DAEMON_IDENTITIES=(plant ephemeris axis-controller mirror-controller drive telemetry weather web indi)
TOPICS=(AxisState AxisCommand TrackReference ControllerStatus OperatorCommand CommandAck SimClock MirrorState
  MirrorCommand MirrorStatus Event EventMark RecorderHealth Weather SkyReadout PointingModelState PlanState AlarmState)
# The 1 kHz loop's topics: their data protection is --streams, ENCRYPT by default (issue 22: signed
# streams carried the mount's data in clear; the measured cost is in tests/bench/README.md,
# bench_security); every other topic's data is encrypted.
STREAMS=(AxisState AxisCommand MirrorState MirrorCommand SimClock)
ROLE_PUBLISH_operator="OperatorCommand PlanState"
ROLE_PUBLISH_observer=""
DOMAIN_MIN=0
DOMAIN_MAX=230
DEFAULT_DAYS=365

usage() {
  sed -n '4,10p' "${BASH_SOURCE[0]}" | sed 's/^# *//'
}
die() {
  echo "pki.sh: $*" >&2
  exit 1
}
usage_error() {
  echo "pki.sh: $*" >&2
  usage >&2
  exit 2
}
need_value() { [ "$2" -ge 2 ] || usage_error "$1: missing value"; }

# ---- dates -------------------------------------------------------------------------------------
# ISO 8601 UTC (2026-12-18T22:00:00Z) from anything date(1) reads; empty on failure.
iso_utc() { date -u -d "$1" +%Y-%m-%dT%H:%M:%SZ 2>/dev/null || true; }
# The same instant for openssl ca -startdate/-enddate.
asn1_time() { date -u -d "$1" +%Y%m%d%H%M%SZ; }

# ---- the two CAs -------------------------------------------------------------------------------
# A minimal `openssl ca` configuration for CA $1 (identity or permissions) in $ks/ca/$1/.
ca_config() {
  local ca="$ks/ca/$1"
  cat >"$ca/openssl.cnf" <<EOF
[ ca ]
default_ca = lmt
[ lmt ]
dir = $ca
database = \$dir/index.txt
new_certs_dir = \$dir/issued
serial = \$dir/serial
crlnumber = \$dir/crlnumber
certificate = \$dir/cert.pem
private_key = \$dir/key.pem
default_md = sha256
default_crl_days = 3650
policy = anything
unique_subject = no
copy_extensions = none
x509_extensions = leaf
[ anything ]
C = optional
O = optional
OU = optional
CN = supplied
[ leaf ]
basicConstraints = critical, CA:false
keyUsage = critical, digitalSignature, keyAgreement
EOF
}

make_ca() {
  local name="$1" cn="$2" ca="$ks/ca/$1"
  mkdir -p "$ca/issued"
  : >"$ca/index.txt"
  echo 1000 >"$ca/serial"
  echo 1000 >"$ca/crlnumber"
  ca_config "$name"
  openssl ecparam -name prime256v1 -genkey -noout -out "$ca/key.pem" 2>/dev/null
  chmod 600 "$ca/key.pem"
  openssl req -x509 -new -key "$ca/key.pem" -sha256 -days 3650 -subj "/C=MX/O=LMT/CN=$cn" \
    -addext "basicConstraints=critical,CA:true" -addext "keyUsage=critical,keyCertSign,cRLSign,digitalSignature" \
    -out "$ca/cert.pem" 2>/dev/null
}

# The identity CA's revocation list: every participant loads it (Authentication/CRL).
make_crl() {
  openssl ca -batch -config "$ks/ca/identity/openssl.cnf" -gencrl -out "$ks/crl.pem" 2>/dev/null ||
    die "could not write the revocation list $ks/crl.pem"
}

# S/MIME-signs $1 with the permissions CA into $2 (the format Cyclone reads).
smime_sign() {
  openssl smime -sign -in "$1" -text -out "$2" -signer "$ks/ca/permissions/cert.pem" \
    -inkey "$ks/ca/permissions/key.pem" 2>/dev/null || die "could not sign $1"
}

# ---- documents ---------------------------------------------------------------------------------
governance_xml() {
  local streams="$1" t protection
  cat <<EOF
<?xml version="1.0" encoding="UTF-8"?>
<!-- LMT governance (deploy/pki.sh): no unauthenticated participant, join access control,
     discovery and liveliness encrypted, read and write access control on every topic. -->
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      <domains><id_range><min>$DOMAIN_MIN</min><max>$DOMAIN_MAX</max></id_range></domains>
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>NONE</rtps_protection_kind>
      <topic_access_rules>
EOF
  for t in "${TOPICS[@]}" '*'; do
    protection=ENCRYPT
    for s in "${STREAMS[@]}"; do [ "$s" = "$t" ] && protection="$streams"; done
    cat <<EOF
        <topic_rule>
          <topic_expression>$t</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>$protection</metadata_protection_kind>
          <data_protection_kind>$protection</data_protection_kind>
        </topic_rule>
EOF
  done
  cat <<EOF
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
EOF
}

# permissions_xml NAME SUBJECT FROM UNTIL "TOPIC..."
permissions_xml() {
  local name="$1" subject="$2" from="$3" until="$4" topics="$5" t
  cat <<EOF
<?xml version="1.0" encoding="UTF-8"?>
<!-- LMT permissions of '$name' (deploy/pki.sh): writes only ${topics:-nothing}; reads every topic. -->
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_permissions.xsd">
  <permissions>
    <grant name="$name">
      <subject_name>$subject</subject_name>
      <validity><not_before>$from</not_before><not_after>$until</not_after></validity>
      <allow_rule>
        <domains><id_range><min>$DOMAIN_MIN</min><max>$DOMAIN_MAX</max></id_range></domains>
EOF
  if [ -n "$topics" ]; then
    echo "        <publish><topics>"
    for t in $topics; do echo "          <topic>$t</topic>"; done
    echo "        </topics>"
    # Every partition: a mount's loop streams and SimClock are in its own, "mount/<id>" (dds::qos::in_mount).
    echo "        <partitions><partition>*</partition></partitions></publish>"
  fi
  cat <<EOF
        <subscribe><topics><topic>*</topic></topics><partitions><partition>*</partition></partitions></subscribe>
      </allow_rule>
      <default>DENY</default>
    </grant>
  </permissions>
</dds>
EOF
}

# ---- identities --------------------------------------------------------------------------------
valid_name() { [[ "$1" =~ ^[a-z][a-z0-9-]{0,31}$ ]]; }
subject_of() { echo "C=MX,O=LMT,OU=$2,CN=$1"; }  # NAME KIND (daemon | operator | observer)

# What identity $1 of kind $2 publishes.
publish_of() {
  case "$2" in
    daemon) echo "${PUBLISH[$1]}" ;;
    operator) echo "$ROLE_PUBLISH_operator" ;;
    observer) echo "$ROLE_PUBLISH_observer" ;;
  esac
}

# issue NAME KIND FROM UNTIL [cert|permissions|both]: the identity's key and certificate and/or
# its signed permissions, valid FROM..UNTIL (ISO UTC).
issue() {
  local name="$1" kind="$2" from="$3" until="$4" what="${5:-both}" dir="$ks/identities/$1" subject
  subject="$(subject_of "$name" "$kind")"
  mkdir -p "$dir"
  echo "$kind" >"$dir/role"
  if [ "$what" != permissions ]; then
    openssl ecparam -name prime256v1 -genkey -noout -out "$dir/key.pem.new" 2>/dev/null
    chmod 600 "$dir/key.pem.new"
    openssl req -new -key "$dir/key.pem.new" -subj "/${subject//,//}" -out "$dir/cert.csr" 2>/dev/null
    openssl ca -batch -config "$ks/ca/identity/openssl.cnf" -in "$dir/cert.csr" -out "$dir/cert.pem.new" -notext \
      -startdate "$(asn1_time "$from")" -enddate "$(asn1_time "$until")" 2>/dev/null ||
      die "the identity CA could not issue a certificate for '$name'"
    rm -f "$dir/cert.csr"
    mv -f "$dir/key.pem.new" "$dir/key.pem"
    mv -f "$dir/cert.pem.new" "$dir/cert.pem"
  fi
  if [ "$what" != cert ]; then
    permissions_xml "$name" "$subject" "$from" "$until" "$(publish_of "$name" "$kind")" >"$dir/permissions.xml"
    smime_sign "$dir/permissions.xml" "$dir/permissions.p7s"
  fi
}

# Validity from --from/--until, else now - 1 h (clock skew between hosts) to now + DAYS.
validity() {
  from="${opt_from:-$(iso_utc "now - 1 hour")}"
  until="${opt_until:-$(iso_utc "now + $opt_days days")}"
  [ -n "$from" ] || usage_error "--from: '$opt_from_raw' is not a date"
  [ -n "$until" ] || usage_error "--until: '$opt_until_raw' is not a date"
}

require_keystore() {
  [ -f "$ks/ca/identity/key.pem" ] && [ -f "$ks/ca/permissions/key.pem" ] ||
    die "'$ks' is not a keystore with its CA keys (create one with: deploy/pki.sh init $ks)"
}

# ---- commands ----------------------------------------------------------------------------------
cmd_init() {
  [ -e "$ks/ca" ] && die "'$ks' already holds a keystore (ca/); remove it first or choose another directory"
  mkdir -p "$ks/identities"
  chmod 700 "$ks"
  make_ca identity "LMT Identity CA"
  make_ca permissions "LMT Permissions CA"
  cp "$ks/ca/identity/cert.pem" "$ks/identity_ca.pem"
  cp "$ks/ca/permissions/cert.pem" "$ks/permissions_ca.pem"
  governance_xml "$opt_streams" >"$ks/governance.xml"
  smime_sign "$ks/governance.xml" "$ks/governance.p7s"
  make_crl
  validity
  local n
  for n in "${DAEMON_IDENTITIES[@]}"; do issue "$n" daemon "$from" "$until"; done
  issue operator operator "$from" "$until"
  issue observer observer "$from" "$until"
  echo "pki.sh: development keystore in $ks: identities ${DAEMON_IDENTITIES[*]} operator observer," \
    "valid $from to $until; streams $opt_streams. The CA keys are in $ks/ca: keep them offline on a real mount."
}

cmd_add() {
  local kind="$1" name="$2"
  require_keystore
  valid_name "$name" || usage_error "NAME: '$name' is not 1-32 of a-z 0-9 - starting with a letter"
  [ -e "$ks/identities/$name" ] && die "identity '$name' exists already (renew it, or revoke it first)"
  if [ "$kind" = daemon ]; then
    [ -n "${PUBLISH[$name]+x}" ] || usage_error "add-daemon: '$name' is not one of: ${DAEMON_IDENTITIES[*]}"
  fi
  validity
  issue "$name" "$kind" "$from" "$until"
  echo "pki.sh: identity '$name' ($kind) added, valid $from to $until"
}

cmd_revoke() {
  local name="$1" dir="$ks/identities/$1"
  require_keystore
  [ -f "$dir/cert.pem" ] || die "no identity '$name' in $ks/identities"
  openssl ca -batch -config "$ks/ca/identity/openssl.cnf" -revoke "$dir/cert.pem" 2>/dev/null ||
    die "could not revoke $dir/cert.pem"
  make_crl
  mkdir -p "$ks/revoked"
  rm -rf "$ks/revoked/$name"
  mv "$dir" "$ks/revoked/$name"
  echo "pki.sh: '$name' revoked: its certificate is in $ks/crl.pem and its files moved to $ks/revoked/$name." \
    "Running daemons re-read crl.pem within 0.5 s of a command or an Event and refuse the identity's from then on;" \
    "participants started from now on refuse its handshake"
}

cmd_renew() {
  require_keystore
  local names=("$@") n kind
  [ ${#names[@]} -gt 0 ] || names=($(ls "$ks/identities"))
  validity
  for n in "${names[@]}"; do
    [ -f "$ks/identities/$n/role" ] || die "no identity '$n' in $ks/identities"
    kind="$(cat "$ks/identities/$n/role")"
    # A renewed certificate replaces the old one: revoke the old so that it cannot come back.
    if [ "$opt_only" != permissions ]; then
      openssl ca -batch -config "$ks/ca/identity/openssl.cnf" -revoke "$ks/identities/$n/cert.pem" \
        -crl_reason superseded 2>/dev/null || die "could not supersede the certificate of '$n'"
    fi
    issue "$n" "$kind" "$from" "$until" "${opt_only:-both}"
    echo "pki.sh: '$n' renewed (${opt_only:-cert and permissions}), valid $from to $until"
  done
  [ "$opt_only" = permissions ] || make_crl
}

cmd_list() {
  [ -d "$ks/identities" ] || die "'$ks' is not a keystore (no identities/)"
  local d n end
  printf '%-20s %-9s %s\n' IDENTITY ROLE "CERTIFICATE NOT AFTER"
  for d in "$ks/identities"/*/; do
    n="$(basename "$d")"
    end="$(openssl x509 -in "$d/cert.pem" -noout -enddate 2>/dev/null | cut -d= -f2)"
    printf '%-20s %-9s %s\n' "$n" "$(cat "$d/role")" "$end"
  done
}

# ---- arguments ---------------------------------------------------------------------------------
command -v openssl >/dev/null || die "openssl is not installed (deploy/setup.sh installs it)"
action="${1:-}"
case "$action" in
  init | add-operator | add-daemon | revoke | renew | list) shift ;;
  -h | --help) usage; exit 0 ;;
  "") usage_error "no command given" ;;
  *) usage_error "unknown command '$action'" ;;
esac
[ $# -ge 1 ] || usage_error "$action: the keystore directory is missing"
ks="$1"
shift
opt_days=$DEFAULT_DAYS
opt_streams=ENCRYPT
opt_role=""
opt_from=""
opt_until=""
opt_from_raw=""
opt_until_raw=""
opt_only=""
names=()
while [ $# -gt 0 ]; do
  case "$1" in
    --days) need_value "$1" $#; opt_days="$2"; shift 2 ;;
    --streams) need_value "$1" $#; opt_streams="$2"; shift 2 ;;
    --role) need_value "$1" $#; opt_role="$2"; shift 2 ;;
    --from) need_value "$1" $#; opt_from_raw="$2"; opt_from="$(iso_utc "$2")"; [ -n "$opt_from" ] || usage_error "--from: '$2' is not a date"; shift 2 ;;
    --until) need_value "$1" $#; opt_until_raw="$2"; opt_until="$(iso_utc "$2")"; [ -n "$opt_until" ] || usage_error "--until: '$2' is not a date"; shift 2 ;;
    --only) need_value "$1" $#; opt_only="$2"; shift 2 ;;
    -*) usage_error "unknown flag '$1'" ;;
    *) names+=("$1"); shift ;;
  esac
done
[[ "$opt_days" =~ ^[0-9]+$ ]] && [ "$opt_days" -ge 1 ] && [ "$opt_days" -le 3650 ] ||
  usage_error "--days: '$opt_days' is not an integer in [1, 3650]"
case "$opt_streams" in SIGN | ENCRYPT) ;; *) usage_error "--streams: '$opt_streams' is not SIGN or ENCRYPT" ;; esac
case "$opt_only" in "" | cert | permissions) ;; *) usage_error "--only: '$opt_only' is not cert or permissions" ;; esac
[ "$action" = init ] && mkdir -p "$ks"
[ -d "$ks" ] || die "'$ks' is not a directory"
ks="$(cd "$ks" && pwd)"

case "$action" in
  init) [ ${#names[@]} -eq 0 ] || usage_error "init: unexpected '${names[0]}'"; cmd_init ;;
  add-operator)
    [ ${#names[@]} -eq 1 ] || usage_error "add-operator: one NAME"
    case "$opt_role" in operator | observer) ;; *) usage_error "--role: '$opt_role' is not operator or observer" ;; esac
    cmd_add "$opt_role" "${names[0]}" ;;
  add-daemon) [ ${#names[@]} -eq 1 ] || usage_error "add-daemon: one NAME"; cmd_add daemon "${names[0]}" ;;
  revoke) [ ${#names[@]} -eq 1 ] || usage_error "revoke: one NAME"; cmd_revoke "${names[0]}" ;;
  renew) cmd_renew "${names[@]+"${names[@]}"}" ;;
  list) cmd_list ;;
esac
