// DDS Security (issue 14) with real daemons, each test on its own domain (20-39) with its own
// keystore made by deploy/pki.sh in the test's directory: the secured stack tracks and switches
// its law; unauthenticated participants, observers, a daemon writing a topic it does not own and
// forged permissions are refused; expired documents are a clear error at start-up; every
// secured daemon killed with SIGKILL and restarted authenticates again and the mount tracks. The
// co-located drive (issue 26), one process and so one identity, drive: it tracks and restarts,
// its parts may not name two identities, it may not write what none of its parts may
// (OperatorCommand, TrackReference), and secured lockstep reproduces lmt-sim co-located too.
#include <gtest/gtest.h>

#include <pthread.h>
#include <sched.h>

#include <cstdlib>
#include <fstream>
#include <map>
#include <thread>

#include "dds/security.hpp"
#include "harness.hpp"
#include "sim/simulation.hpp"
#include "stack_support.hpp"
#include "util/clock.hpp"

using namespace lmt;
using namespace lmt::testing;
namespace fs = std::filesystem;

namespace {

const fs::path kRepo = LMT_SOURCE_DIR;

/// Runs a shell command with stdout and stderr into files of the test's directory.
CommandResult run(Stack& st, const std::string& cmd, const std::string& env = "") {
  const fs::path out = st.dir() / "cmd.out", err = st.dir() / "cmd.err";
  const std::string line = env + " timeout 60 " + cmd + " > '" + out.string() + "' 2> '" + err.string() + "'";
  const int rc = std::system(line.c_str());
  return {WIFEXITED(rc) ? WEXITSTATUS(rc) : -1, read_file(out), read_file(err)};
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

/// `p` in single quotes for the shell (appended, not concatenated: GCC 12's -Wrestrict).
std::string q(const fs::path& p) {
  std::string s(1, '\'');
  s.append(p.string());
  s.push_back('\'');
  return s;
}

/// A development keystore (deploy/pki.sh init) in the test's directory.
fs::path make_keystore(Stack& st, const std::string& name = "keystore") {
  const fs::path ks = st.dir() / name;
  const auto r = run(st, (kRepo / "deploy" / "pki.sh").string() + " init " + q(ks));
  EXPECT_EQ(r.status, 0) << r.out << r.err;
  return ks;
}

CommandResult pki(Stack& st, const std::string& args) {
  return run(st, (kRepo / "deploy" / "pki.sh").string() + " " + args);
}

/// lmt-intruder on the test's domain; `args` after --domain, `env` before the command.
CommandResult intruder(Stack& st, const std::string& args, const std::string& env = "") {
  return run(st, bin("lmt-intruder").string() + " --domain " + std::to_string(st.domain()) + " " + args, env);
}

std::vector<std::string> as(const fs::path& ks, const std::string& identity, std::vector<std::string> args) {
  args.insert(args.begin(), {"--keystore", ks.string(), "--identity", identity});
  return args;
}

std::vector<std::string> daemon(const fs::path& ks, std::vector<std::string> args = {}) {
  args.insert(args.begin(), {"--mode", "realtime", "--keystore", ks.string()});
  return args;
}

/// A Cyclone configuration file with a Security section for `identity`, its permissions from
/// `permissions`, the identity CA `identity_ca`: a participant that does not go through
/// lmt::dds's checks (as an attacker's would not).
fs::path raw_security_config(Stack& st, const fs::path& ks, const fs::path& identity_dir, const fs::path& permissions,
                             const fs::path& identity_ca) {
  const fs::path f = st.dir() / "raw-security.xml";
  std::ofstream(f) << "<CycloneDDS xmlns=\"https://cdds.io/config\"><Domain Id=\"any\"><Security>"
                   << "<Authentication><IdentityCA>file:" << identity_ca.string() << "</IdentityCA>"
                   << "<IdentityCertificate>file:" << (identity_dir / "cert.pem").string() << "</IdentityCertificate>"
                   << "<PrivateKey>file:" << (identity_dir / "key.pem").string() << "</PrivateKey></Authentication>"
                   << "<AccessControl><PermissionsCA>file:" << (ks / "permissions_ca.pem").string()
                   << "</PermissionsCA><Governance>file:" << (ks / "governance.p7s").string() << "</Governance>"
                   << "<Permissions>file:" << permissions.string() << "</Permissions></AccessControl>"
                   << "</Security></Domain></CycloneDDS>\n";
  return f;
}
std::string with_config(const fs::path& xml) {
  return "CYCLONEDDS_URI='file://" + (default_deploy_dir() / "cyclonedds.xml").string() + ",file://" + xml.string() +
         "'";
}

/// `name`'s permissions with OperatorCommand added to what it publishes (or a publish rule made
/// for it), signed with the certificate and key given: the forgery of Cyclone #1546.
fs::path forge_permissions(Stack& st, const fs::path& xml, const fs::path& cert, const fs::path& key) {
  std::string doc = read_file(xml);
  const std::string subscribe = "<subscribe>";
  doc.replace(doc.find(subscribe), 0, "<publish><topics><topic>OperatorCommand</topic></topics></publish>\n        ");
  const fs::path forged_xml = st.dir() / "forged.xml", forged = st.dir() / "forged.p7s";
  std::ofstream(forged_xml) << doc;
  const auto r = run(st, "openssl smime -sign -text -in " + q(forged_xml) + " -out " + q(forged) + " -signer " + q(cert) +
                             " -inkey " + q(key));
  EXPECT_EQ(r.status, 0) << r.err;
  return forged;
}

/// Starts `program` as deploy/stack.sh does in realtime mode where SCHED_FIFO is permitted: the
/// controllers whole at SCHED_FIFO 60 (stack.sh's `chrt -f 60`: the child inherits this thread's
/// policy), the others at normal scheduling (the plant raises its own step thread with the
/// --rt-priority 80 --mlock it is given), every receive thread at SCHED_FIFO 70. Without it, on this 2-core machine under other builds,
/// the controllers' stalls beyond the plant's 50 ms watchdog spend their recovery budget.
pid_t start_as_stack_sh(Stack& st, const std::string& program, std::vector<std::string> args, const std::string& label) {
  const bool controller = program == "lmt-axis-controller" || program == "lmt-mirror-controller";
  sched_param fifo{};
  fifo.sched_priority = 60;
  const bool raised = controller && pthread_setschedparam(pthread_self(), SCHED_FIFO, &fifo) == 0;
  if (program == "lmt-plant") args.insert(args.end(), {"--rt-priority", "80", "--mlock"});
  args.push_back("--rt-recv");  // Cyclone's receive thread at SCHED_FIFO 70 where permitted
  const pid_t pid = st.start(program, std::move(args), label);
  if (raised) {
    sched_param normal{};
    pthread_setschedparam(pthread_self(), SCHED_OTHER, &normal);
  }
  return pid;
}

}  // namespace

// ---- the secured stack ------------------------------------------------------------------------

TEST(Secured, TheStackTracksAndSwitchesItsLawAndRefusesWhoeverMayNotAct) {
  const std::string star = star_up_now();
  ASSERT_FALSE(star.empty());
  Stack st(20, "secured");
  const fs::path ks = make_keystore(st);
  dds::use_security(ks, "telemetry");  // this process's observer reads as the recorder does
  Observer obs(20);
  for (const char* d : {"lmt-plant", "lmt-ephemeris", "lmt-axis-controller"}) st.start(d, daemon(ks));
  for (const char* d : {"lmt-plant", "lmt-ephemeris", "lmt-axis-controller"})
    ASSERT_TRUE(st.wait_log(d, "ready")) << d << ":\n" << st.log(d);
  EXPECT_NE(st.log("lmt-plant").find("DDS Security: identity 'plant'"), std::string::npos) << st.log("lmt-plant");

  auto r = st.lmtctl(as(ks, "operator", {"track", "--star", star}));
  ASSERT_EQ(r.status, 0) << r.out << r.err << st.log("lmt-ephemeris");
  r = st.lmtctl(as(ks, "operator", {"--timeout", "90", "wait", "on-target"}));
  ASSERT_EQ(r.status, 0) << r.out << r.err << st.log("lmt-axis-controller");
  r = st.lmtctl(as(ks, "operator", {"controller", "idc"}));
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  ASSERT_TRUE(obs.wait([](const Observer::Last& l) { return l.controller == "idc" && l.on_target; }, 10));

  // An observer reads the status and may not command.
  r = st.lmtctl(as(ks, "observer", {"--json", "status"}));
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("\"mode\":\"TRACKING\""), std::string::npos) << r.out;
  r = st.lmtctl(as(ks, "observer", {"slew", "--az", "10", "--alt", "30"}));
  EXPECT_EQ(r.status, 2) << r.out << r.err;
  EXPECT_NE(r.err.find("not permitted"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("'observer'"), std::string::npos) << r.err;

  // A plain participant sees nothing and reaches no one.
  r = st.lmtctl({"--timeout", "3", "status"});
  EXPECT_EQ(r.status, 3) << r.out << r.err;
  r = st.lmtctl({"--timeout", "3", "slew", "--az", "10", "--alt", "30"});
  EXPECT_EQ(r.status, 3) << r.out << r.err;
  EXPECT_NE(r.err.find("no owner"), std::string::npos) << r.err;

  // Full torque from an unauthenticated AxisCommand writer, then slews: matched by no one, and
  // the mount stays on target.
  obs.take_max_err();
  r = intruder(st, "--topic AxisCommand --duration 3");
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  EXPECT_NE(r.out.find("\"matched\":0,"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("\"publications\":0}"), std::string::npos) << "an unauthenticated participant saw topics: " << r.out;
  r = intruder(st, "--topic OperatorCommand --duration 1");
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  EXPECT_NE(r.out.find("\"matched\":0,"), std::string::npos) << r.out;
  const double worst = obs.take_max_err();
  const auto l = obs.last();
  EXPECT_EQ(l.mode, "TRACKING");
  EXPECT_TRUE(l.on_target);
  EXPECT_EQ(l.controller, "idc");
  EXPECT_LT(worst, 1.0) << "arcsec, while the unauthenticated writers ran";

  // The ephemeris's identity may not write AxisCommand (it owns TrackReference only).
  r = intruder(st, "--keystore " + q(ks) + " --identity ephemeris --topic AxisCommand --duration 1");
  EXPECT_EQ(r.status, 4) << r.out << r.err;
  EXPECT_NE(r.out.find("\"refused\":\"writer\""), std::string::npos) << r.out;
  // ... and an operator's may (the same helper is not refused for what is granted).
  r = intruder(st, "--keystore " + q(ks) + " --identity operator --topic OperatorCommand --duration 0.5");
  EXPECT_EQ(r.status, 0) << r.out << r.err;
  std::printf("secured: tracking %s with idc; largest error %.3f arcsec while unauthenticated writers ran\n",
              star.c_str(), worst);
}

// ---- an Event's source is its writer's identity (issue 22) --------------------------------------

TEST(Secured, AnEventWhoseSourceIsNotItsWritersIdentityIsNotShown) {
  Stack st(25, "event-source");
  const fs::path ks = make_keystore(st);
  // The recorder's identity may write Events (its own alarms), so permissions let it write any
  // source: the receivers check the source against the writer's authenticated identity.
  const std::vector<std::pair<std::string, std::string>> writers = {
      {"telemetry", "lmt-plant"}, {"telemetry", "lmt-telemetry"}, {"plant", "lmt-plant"}, {"telemetry", "lmt-drive"}};
  // lmt-web as the stack runs it secured (identity web), on HTTP port 18025.
  st.start("lmt-web", {"--keystore", ks.string(), "--identity", "web", "--http", "127.0.0.1:18025"});
  ASSERT_TRUE(st.wait_log("lmt-web", "ready")) << st.log("lmt-web");
  for (const auto& [identity, source] : writers)
    st.start("lmt-intruder", {"--keystore", ks.string(), "--identity", identity, "--topic", "Event", "--source", source,
                              "--duration", "40"},
             "intruder-" + identity + "-" + source);
  // lmtctl as the observer, watching for 15 s (secured discovery takes a few seconds).
  const auto r = run(st, "timeout -s INT 15 " + bin("lmtctl").string() + " --domain " + std::to_string(st.domain()) +
                             " --keystore " + q(ks) + " --identity observer events --watch");
  EXPECT_EQ(r.status, 124) << "timeout ends the watch (124), lmtctl did not fail first\n" << r.err;
  EXPECT_NE(r.out.find("an Event of lmt-plant written as plant"), std::string::npos) << r.out << r.err;
  EXPECT_NE(r.out.find("an Event of lmt-telemetry written as telemetry"), std::string::npos) << r.out << r.err;
  EXPECT_EQ(r.out.find("an Event of lmt-plant written as telemetry"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("an Event of lmt-drive"), std::string::npos) << r.out;
  EXPECT_NE(r.err.find("an Event not shown: source 'lmt-plant' from identity 'telemetry', which writes the Events of "
                       "lmt-telemetry only"),
            std::string::npos)
      << r.err;
  EXPECT_NE(r.err.find("source 'lmt-drive' from identity 'telemetry'"), std::string::npos) << r.err;
  // Said once per refusal, not once per Event (each intruder wrote hundreds by now).
  std::size_t lines = 0;
  for (std::size_t at = 0; (at = r.err.find("an Event not shown", at)) != std::string::npos; ++at) ++lines;
  EXPECT_EQ(lines, 2u) << r.err;
  // lmt-web's /api/events: the same two shown, the forged ones not, and its log says why.
  const auto web = run(st, "curl -sf http://127.0.0.1:18025/api/events");
  ASSERT_EQ(web.status, 0) << web.err;
  EXPECT_NE(web.out.find("an Event of lmt-plant written as plant"), std::string::npos) << web.out.substr(0, 2000);
  EXPECT_NE(web.out.find("an Event of lmt-telemetry written as telemetry"), std::string::npos) << web.out.substr(0, 2000);
  EXPECT_EQ(web.out.find("an Event of lmt-plant written as telemetry"), std::string::npos);
  EXPECT_EQ(web.out.find("an Event of lmt-drive"), std::string::npos);
  EXPECT_NE(st.log("lmt-web").find("an Event not shown"), std::string::npos) << st.log("lmt-web");
}

// ---- a revoked identity is refused without restarting the stack (issue 22) ----------------------

TEST(Secured, ARevokedIdentityIsRefusedWithinASecondWithoutRestartingTheStack) {
  Stack st(26, "revoke");
  const fs::path ks = make_keystore(st);
  auto r = pki(st, "add-operator " + q(ks) + " alice --role operator");
  ASSERT_EQ(r.status, 0) << r.err;
  // The one who holds alice's key keeps a copy of it: the revocation must stop that copy.
  const fs::path stolen = st.dir() / "stolen";
  fs::copy(ks, stolen, fs::copy_options::recursive);
  for (const char* d : {"lmt-plant", "lmt-axis-controller"}) st.start(d, daemon(ks));
  for (const char* d : {"lmt-plant", "lmt-axis-controller"}) ASSERT_TRUE(st.wait_log(d, "ready")) << d << st.log(d);
  r = st.lmtctl(as(stolen, "alice", {"--timeout", "30", "controller", "idc"}));
  ASSERT_EQ(r.status, 0) << "alice, before the revocation: " << r.out << r.err << st.log("lmt-axis-controller");
  // A participant of alice's that stays: slews at 10 Hz, matched before the revocation.
  st.start("lmt-intruder", {"--keystore", stolen.string(), "--identity", "alice", "--topic", "OperatorCommand",
                            "--rate", "10", "--duration", "60"},
           "alice-stays");
  ASSERT_TRUE(st.wait_log("lmt-axis-controller", "command 'slew' (intruder-", 30)) << st.log("lmt-axis-controller");

  r = pki(st, "revoke " + q(ks) + " alice");
  ASSERT_EQ(r.status, 0) << r.err;
  const auto revoked_at = std::chrono::steady_clock::now();
  // The participant that stayed is refused from its next command on: within 1 s of the revocation
  // (the CRL is looked at every 0.5 s, commands come every 0.1 s).
  ASSERT_TRUE(st.wait_log("lmt-axis-controller", "refused: from", 5)) << st.log("lmt-axis-controller");
  const double refused_after_s = seconds_since(revoked_at);
  EXPECT_LT(refused_after_s, 1.0);
  std::this_thread::sleep_for(std::chrono::seconds(2));
  const std::string log = st.log("lmt-axis-controller");
  const auto first_refusal = log.find("refused: from");
  EXPECT_NE(log.find("identity 'alice'", first_refusal), std::string::npos) << log.substr(first_refusal, 400);
  EXPECT_NE(log.find("revoked: alice"), std::string::npos) << "the CRL's re-reading is logged";
  // After the first refusal, no slew of the staying participant is taken again.
  std::size_t taken_after = 0;
  for (auto at = log.find("command 'slew' (intruder-", first_refusal); at != std::string::npos;
       at = log.find("command 'slew' (intruder-", at + 1)) {
    const auto eol = log.find('\n', at);
    if (log.substr(at, eol - at).find("refused") == std::string::npos) ++taken_after;
  }
  EXPECT_EQ(taken_after, 0u) << log.substr(first_refusal);
  // A new participant with the stolen key: REJECTED with the reason, and nothing changes.
  r = st.lmtctl(as(stolen, "alice", {"--timeout", "30", "controller", "nbc-stsm"}));
  EXPECT_NE(r.status, 0) << r.out << r.err;
  EXPECT_NE((r.out + r.err).find("identity 'alice' is revoked"), std::string::npos) << r.out << r.err;
  r = st.lmtctl(as(ks, "observer", {"--json", "status"}));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("\"controller\":\"idc\""), std::string::npos) << r.out;
  // The daemons were never restarted, and the operator still commands.
  for (const char* d : {"lmt-plant", "lmt-axis-controller"}) EXPECT_EQ(st.log(d).find("ready"), st.log(d).rfind("ready")) << d;
  r = st.lmtctl(as(ks, "operator", {"--timeout", "30", "controller", "tida-pbc"}));
  EXPECT_EQ(r.status, 0) << r.out << r.err;
  std::printf("revoked: the staying participant refused %.2f s after pki.sh revoke, no daemon restarted\n",
              refused_after_s);
}

// ---- forged permissions (Cyclone #1546) --------------------------------------------------------

TEST(Secured, PermissionsAnIdentitySignsItselfAreRejectedBecauseIdentitiesDoNotComeFromThePermissionsCA) {
  Stack st(21, "forged");
  const fs::path ks = make_keystore(st);
  const fs::path observer = ks / "identities" / "observer";
  const fs::path forged = forge_permissions(st, observer / "permissions.xml", observer / "cert.pem", observer / "key.pem");

  // Cyclone itself, without lmt's checks: the participant is refused.
  const fs::path xml = raw_security_config(st, ks, observer, forged, ks / "identity_ca.pem");
  auto r = intruder(st, "--topic OperatorCommand --duration 0.5", with_config(xml));
  EXPECT_EQ(r.status, 4) << r.out << r.err;
  EXPECT_NE(r.out.find("\"refused\":\"participant\""), std::string::npos) << r.out << r.err;

  // lmt's check before Cyclone names the file.
  fs::copy_file(forged, observer / "permissions.p7s", fs::copy_options::overwrite_existing);
  r = st.lmtctl(as(ks, "observer", {"--timeout", "2", "slew", "--az", "10", "--alt", "30"}));
  EXPECT_EQ(r.status, 2) << r.out << r.err;
  EXPECT_NE(r.err.find((observer / "permissions.p7s").string() + "' is not signed by the permissions CA"),
            std::string::npos)
      << r.err;

  // The control: had the identity come from the permissions CA (one CA for both), the same
  // forgery would be accepted by Cyclone 0.10.2 (#1546). This is why pki.sh keeps two CAs.
  const fs::path mallory = st.dir() / "mallory";
  fs::create_directories(mallory);
  const fs::path pca = ks / "ca" / "permissions";
  r = run(st, "openssl ecparam -name prime256v1 -genkey -noout -out " + q(mallory / "key.pem") +
                  " && openssl req -new -key " + q(mallory / "key.pem") + " -subj /C=MX/O=LMT/OU=observer/CN=observer" +
                  " -out " + q(mallory / "csr.pem") + " && openssl x509 -req -in " + q(mallory / "csr.pem") + " -CA " +
                  q(pca / "cert.pem") + " -CAkey " + q(pca / "key.pem") + " -CAcreateserial -days 1 -out " +
                  q(mallory / "cert.pem"));
  ASSERT_EQ(r.status, 0) << r.err;
  const fs::path forged_by_mallory =
      forge_permissions(st, observer / "permissions.xml", mallory / "cert.pem", mallory / "key.pem");
  const fs::path xml2 = raw_security_config(st, ks, mallory, forged_by_mallory, ks / "permissions_ca.pem");
  r = intruder(st, "--topic OperatorCommand --duration 0.5", with_config(xml2));
  EXPECT_EQ(r.status, 0) << "with one CA the forgery was not accepted: has Cyclone fixed #1546? " << r.out << r.err;
  std::printf("forged permissions: refused with separate CAs; accepted with one CA (Cyclone #1546)\n");
}

// ---- validity -----------------------------------------------------------------------------------

TEST(Secured, AnExpiredCertificateOrPermissionsDocumentIsAClearErrorNamingTheFileAndTheDate) {
  Stack st(22, "expired");
  const fs::path ks = make_keystore(st);
  const std::string plant = bin("lmt-plant").string() + " --domain 22 --mode realtime --keystore " + q(ks);
  auto r = pki(st, "renew " + q(ks) + " plant --from 2020-01-01T00:00:00Z --until 2021-01-01T00:00:00Z --only cert");
  ASSERT_EQ(r.status, 0) << r.err;
  r = run(st, plant);
  EXPECT_EQ(r.status, 2) << r.out << r.err;
  const std::string cert = (ks / "identities" / "plant" / "cert.pem").string();
  EXPECT_NE(r.err.find("identity certificate '" + cert + "' expired on 2021-01-01T00:00:00Z"), std::string::npos)
      << r.err;
  EXPECT_NE(r.err.find("deploy/pki.sh renew"), std::string::npos) << r.err;

  r = pki(st, "renew " + q(ks) + " plant");
  ASSERT_EQ(r.status, 0) << r.err;
  r = pki(st, "renew " + q(ks) + " plant --from 2024-06-01T00:00:00Z --until 2025-06-30T12:00:00Z --only permissions");
  ASSERT_EQ(r.status, 0) << r.err;
  r = run(st, plant);
  EXPECT_EQ(r.status, 2) << r.out << r.err;
  const std::string perm = (ks / "identities" / "plant" / "permissions.p7s").string();
  EXPECT_NE(r.err.find("permissions '" + perm + "' expired on 2025-06-30T12:00:00Z"), std::string::npos) << r.err;

  // Not yet valid, for lmtctl too.
  r = pki(st, "renew " + q(ks) + " operator --from 2040-01-01T00:00:00Z --until 2041-01-01T00:00:00Z");
  ASSERT_EQ(r.status, 0) << r.err;
  const auto c = st.lmtctl(as(ks, "operator", {"status"}));
  EXPECT_EQ(c.status, 2) << c.err;
  EXPECT_NE(c.err.find("is not valid before 2040-01-01T00:00:00Z"), std::string::npos) << c.err;

  // A revoked identity's files are gone from identities/: it cannot start.
  r = pki(st, "revoke " + q(ks) + " observer");
  ASSERT_EQ(r.status, 0) << r.err;
  const auto o = st.lmtctl(as(ks, "observer", {"status"}));
  EXPECT_EQ(o.status, 2) << o.err;
  EXPECT_NE(o.err.find("no identity 'observer'"), std::string::npos) << o.err;
}

// ---- restarts (Cyclone #1548) -------------------------------------------------------------------

TEST(Secured, EachDaemonKilledAndRestartedAuthenticatesAgainAndTheMountTracks) {
  const std::string star = star_up_now();
  ASSERT_FALSE(star.empty());
  Stack st(23, "restarts");
  const fs::path ks = make_keystore(st);
  dds::use_security(ks, "telemetry");
  Observer obs(23);
  const std::string plant_state = (st.dir() / "plant.json").string(), eph_state = (st.dir() / "eph.json").string();
  fs::create_directories(st.dir() / "telemetry");
  const std::map<std::string, std::vector<std::string>> args = {
      {"lmt-plant", daemon(ks, {"--state-file", plant_state})},
      {"lmt-ephemeris", daemon(ks, {"--state-file", eph_state})},
      {"lmt-axis-controller", daemon(ks)},
      {"lmt-mirror-controller", daemon(ks, {"--state-file", (st.dir() / "mirror.json").string()})},
      {"lmt-telemetry", {"--keystore", ks.string(), "--dir", (st.dir() / "telemetry").string()}}};
  const std::vector<std::string> order = {"lmt-telemetry", "lmt-plant", "lmt-ephemeris", "lmt-axis-controller",
                                          "lmt-mirror-controller"};
  std::map<std::string, pid_t> pids;
  std::map<std::string, int> generation;
  for (const auto& d : order) pids[d] = start_as_stack_sh(st, d, args.at(d), d + "-0");
  for (const auto& d : order) ASSERT_TRUE(st.wait_log(d + "-0", "ready")) << st.log(d + "-0");
  // Its time comes from the plant's SimClock, which a secured participant may hear a moment
  // after it says ready (authentication): before it, a track is refused "no time yet".
  ASSERT_TRUE(st.wait_log("lmt-ephemeris-0", "first SimClock")) << st.log("lmt-ephemeris-0");
  // The ephemeris (normal scheduling beside the SCHED_FIFO controllers, on 2 cores) may take
  // seconds to plan the track: a longer timeout than lmtctl's 5 s.
  auto r = st.lmtctl(as(ks, "operator", {"--timeout", "30", "track", "--star", star}));
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  r = st.lmtctl(as(ks, "operator", {"--timeout", "90", "wait", "on-target"}));
  ASSERT_EQ(r.status, 0) << r.out << r.err;

  for (const auto& d : order) {
    const auto t0 = std::chrono::steady_clock::now();
    st.kill9(pids[d]);
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
    const std::string label = d + "-" + std::to_string(++generation[d]);
    pids[d] = start_as_stack_sh(st, d, args.at(d), label);
    ASSERT_TRUE(st.wait_log(label, "ready", 30)) << st.log(label);
    const TimeNs restarted = Clock::wall_now();
    ASSERT_TRUE(obs.wait(
        [&](const Observer::Last& l) { return l.status_t_ns > restarted && l.mode == "TRACKING" && l.on_target; }, 60))
        << d << " restarted; mode " << obs.last().mode << "\n" << st.log(label) << obs.event_text();
    // The restarted daemon is authenticated and matched: it answers, or it hears the plant.
    if (d == "lmt-mirror-controller") {
      // Accepted is the answer that proves it (--no-wait): the spin-up itself takes minutes.
      r = st.lmtctl(as(ks, "operator", {"--timeout", "20", "--no-wait", "mirror", "focal-length", "1.0"}));
      EXPECT_EQ(r.status, 0) << r.out << r.err << st.log(label);
    } else if (d == "lmt-telemetry") {
      EXPECT_TRUE(st.wait_log(label, "AxisState: 1 writer matched", 20)) << st.log(label);
    } else {
      r = st.lmtctl(as(ks, "operator", {"--timeout", "20", "controller", d == "lmt-axis-controller" ? "nbc-stsm" : "idc"}));
      EXPECT_EQ(r.status, 0) << d << ": " << r.out << r.err;
    }
    for (const auto& other : order) EXPECT_TRUE(st.running(pids[other])) << other << " died after " << d << "'s restart";
    std::printf("%s killed (SIGKILL) and restarted: TRACKING on target again %.1f s later\n", d.c_str(),
                seconds_since(t0));
  }
}

// ---- the co-located drive, secured (issue 26) -----------------------------------------------------

/// lmt-drive's command line: the plant, the axis controller and the mirror controller, each part
/// realtime, secured with `ks`, and with its own --domain (Stack::start gives the first part its
/// own). No --identity: the process authenticates as its one identity, drive, by default.
/// The plant and the mirror controller keep their state in `dir` for a restart.
std::vector<std::string> drive_args(const Stack& st, const fs::path& ks, const fs::path& dir) {
  const std::vector<std::string> each{"--mode", "realtime", "--keystore", ks.string(), "--rt-recv"};
  auto plant = each, mirror = each;
  plant.insert(plant.end(), {"--state-file", (dir / "plant.json").string()});
  mirror.insert(mirror.end(), {"--state-file", (dir / "mirror.json").string()});
  return drive_line({plant, each, mirror}, st.domain());
}

TEST(Secured, TheCoLocatedDriveIsOneIdentityThatTracksRestartsAndWritesNothingItsPartsMayNot) {
  const std::string star = star_up_now();
  ASSERT_FALSE(star.empty());
  Stack st(26, "drive");
  const fs::path ks = make_keystore(st);
  dds::use_security(ks, "telemetry");
  Observer obs(26);
  // Parts that name two identities are refused before any participant exists, naming both.
  const pid_t bad = st.start("lmt-drive", {"--keystore", ks.string(), "--identity", "plant", "--", "--domain", "26",
                                           "--keystore", ks.string(), "--identity", "axis-controller"},
                             "drive-refused");
  EXPECT_EQ(st.wait_exit(bad, 10), 2) << st.log("drive-refused");
  EXPECT_NE(st.log("drive-refused").find("lmt-plant: 'plant', lmt-axis-controller: 'axis-controller'"), std::string::npos)
      << st.log("drive-refused");

  const auto args = drive_args(st, ks, st.dir());
  pid_t drive = st.start("lmt-drive", args, "drive-0");
  st.start("lmt-ephemeris", daemon(ks, {"--state-file", (st.dir() / "eph.json").string()}));
  ASSERT_TRUE(st.wait_log("lmt-ephemeris", "ready")) << st.log("lmt-ephemeris");
  ASSERT_TRUE(st.wait_log("drive-0", "lmt-mirror-controller ready")) << st.log("drive-0");
  EXPECT_NE(st.log("drive-0").find("DDS Security: identity 'drive'"), std::string::npos) << st.log("drive-0");
  EXPECT_EQ(st.log("drive-0").find("DDS Security: identity 'plant'"), std::string::npos) << st.log("drive-0");
  ASSERT_TRUE(st.wait_log("lmt-ephemeris", "first SimClock")) << st.log("lmt-ephemeris");

  // An operator's lmtctl takes drive as the owner of the axis and mirror commands.
  auto r = st.lmtctl(as(ks, "operator", {"--timeout", "30", "track", "--star", star}));
  ASSERT_EQ(r.status, 0) << r.out << r.err << st.log("lmt-ephemeris");
  r = st.lmtctl(as(ks, "operator", {"--timeout", "90", "wait", "on-target"}));
  ASSERT_EQ(r.status, 0) << r.out << r.err << st.log("drive-0");
  r = st.lmtctl(as(ks, "operator", {"--timeout", "20", "controller", "idc"}));
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  ASSERT_TRUE(obs.wait([](const Observer::Last& l) { return l.controller == "idc" && l.on_target; }, 10));
  r = st.lmtctl(as(ks, "operator", {"--timeout", "20", "--no-wait", "mirror", "focal-length", "1.0"}));
  EXPECT_EQ(r.status, 0) << r.out << r.err;
  r = st.lmtctl(as(ks, "observer", {"--timeout", "10", "controller", "nbc-stsm"}));
  EXPECT_EQ(r.status, 2) << r.out << r.err;

  // drive writes exactly what its parts may: not the operators' commands, not the ephemeris's
  // track; and what it may write is granted (the same helper is not refused for it).
  for (const char* topic : {"OperatorCommand", "TrackReference"}) {
    r = intruder(st, "--keystore " + q(ks) + " --identity drive --topic " + topic + " --duration 1");
    EXPECT_EQ(r.status, 4) << topic << ": " << r.out << r.err;
    EXPECT_NE(r.out.find("\"refused\":\"writer\""), std::string::npos) << topic << ": " << r.out;
  }
  r = intruder(st, "--keystore " + q(ks) + " --identity drive --topic Event --source lmt-plant --duration 0.5");
  EXPECT_EQ(r.status, 0) << r.out << r.err;
  const auto l = obs.last();
  EXPECT_EQ(l.mode, "TRACKING");
  EXPECT_TRUE(l.on_target);

  // Killed with SIGKILL and restarted, it authenticates again and the mount tracks.
  const auto t0 = std::chrono::steady_clock::now();
  st.kill9(drive);
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  drive = st.start("lmt-drive", args, "drive-1");
  ASSERT_TRUE(st.wait_log("drive-1", "lmt-axis-controller ready", 30)) << st.log("drive-1");
  const TimeNs restarted = Clock::wall_now();
  ASSERT_TRUE(obs.wait(
      [&](const Observer::Last& x) { return x.status_t_ns > restarted && x.mode == "TRACKING" && x.on_target; }, 60))
      << "mode " << obs.last().mode << "\n" << st.log("drive-1") << obs.event_text();
  r = st.lmtctl(as(ks, "operator", {"--timeout", "20", "controller", "tida-pbc"}));
  EXPECT_EQ(r.status, 0) << r.out << r.err;
  std::printf("secured co-located drive: tracking %s; killed and restarted, on target again %.1f s later\n",
              star.c_str(), seconds_since(t0));
}

// ---- lockstep, secured ---------------------------------------------------------------------------

/// The secured stack in lockstep against lmt-sim: separate, or co-located (lmt-drive as drive).
void secured_lockstep(int domain, bool colocated) {
  Stack st(domain, colocated ? "lockstep-drive" : "lockstep");
  const fs::path ks = make_keystore(st);
  dds::use_security(ks, "telemetry");
  Json sc = load_json_file(default_deploy_dir() / "scenarios" / "regulus-2023-03-01.json");
  sc["controller"] = "nbc-stsm";
  sc["duration_s"] = 10.0;
  const auto file = st.dir() / "scenario.json";
  std::ofstream(file) << sc.dump(2);
  Observer obs(domain);
  const std::vector<std::string> args{"--mode", "lockstep", "--scenario", file.string(), "--keystore", ks.string()};
  if (colocated) {
    st.start("lmt-drive", drive_line({args, args}, domain), "lmt-axis-controller");  // one identity: drive'
    st.start("lmt-ephemeris", args);
  } else {
    for (const char* d : {"lmt-plant", "lmt-ephemeris", "lmt-axis-controller"}) st.start(d, args);
  }
  ASSERT_TRUE(obs.wait([](const Observer::Last& l) { return l.seq >= 10000; }, 150))
      << "stack reached step " << obs.last().seq << "\n" << st.log("lmt-plant") << st.log("lmt-axis-controller");
  if (colocated) {
    EXPECT_NE(st.log("lmt-axis-controller").find("DDS Security: identity 'drive'"), std::string::npos)
        << st.log("lmt-axis-controller");
  }
  const config::Scenario s = config::Scenario::from_json(sc, "scenario");
  const auto ref = config::make_reference(s, env());
  const sim::RunResult batch = sim::run_closed_loop(s, env(), ref, "nbc-stsm", {});
  const auto d = obs.last();
  const double dq = (d.q - batch.final_state.q).cwiseAbs().maxCoeff();
  const double dqd = (d.qd - batch.final_state.qd).cwiseAbs().maxCoeff();
  std::printf("secured lockstep (%s) vs lmt-sim after 10000 steps: |dq| = %.3e rad, |dqd| = %.3e rad/s\n",
              colocated ? "co-located, drive" : "separate", dq, dqd);
  EXPECT_LE(dq, 1e-9);
  EXPECT_LE(dqd, 1e-9);
}

TEST(Secured, LockstepStillReproducesTheBatchRunToOneNanoradian) { secured_lockstep(24, false); }
TEST(Secured, LockstepCoLocatedAsDriveStillReproducesTheBatchRunToOneNanoradian) { secured_lockstep(27, true); }
