#include "dds/security.hpp"

#include <openssl/bio.h>
#include <openssl/err.h>
#include <openssl/pem.h>
#include <openssl/pkcs7.h>
#include <openssl/sha.h>
#include <openssl/x509.h>
#include <openssl/x509v3.h>
#include <spdlog/spdlog.h>

#include <array>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <memory>
#include <mutex>
#include <vector>

#include "util/clock.hpp"
#include "util/config.hpp"

namespace lmt::dds {

namespace fs = std::filesystem;

namespace {

std::optional<KeystoreFiles> installed;  ///< use_security's

template <class T, void (*F)(T*)>
struct Deleter {
  void operator()(T* p) const { F(p); }
};
using BioPtr = std::unique_ptr<BIO, Deleter<BIO, BIO_free_all>>;
using X509Ptr = std::unique_ptr<X509, Deleter<X509, X509_free>>;
using Pkcs7Ptr = std::unique_ptr<PKCS7, Deleter<PKCS7, PKCS7_free>>;
using StorePtr = std::unique_ptr<X509_STORE, Deleter<X509_STORE, X509_STORE_free>>;

std::string openssl_error() {
  const unsigned long e = ERR_get_error();
  ERR_clear_error();
  if (e == 0) return "no detail from OpenSSL";
  char buf[256];
  ERR_error_string_n(e, buf, sizeof buf);
  return buf;
}

std::string date(TimeNs t) { return format_utc_iso8601(t, 0); }

void require_file(const fs::path& p, const std::string& what) {
  std::error_code ec;
  if (!fs::is_regular_file(p, ec))
    throw ConfigError(what + " '" + p.string() + "' not found (create a keystore with: deploy/pki.sh init DIR)");
}

X509Ptr read_certificate(const fs::path& p, const std::string& what) {
  require_file(p, what);
  BioPtr bio(BIO_new_file(p.c_str(), "r"));
  X509Ptr cert(bio ? PEM_read_bio_X509(bio.get(), nullptr, nullptr, nullptr) : nullptr);
  if (!cert) throw ConfigError(what + " '" + p.string() + "' is not a PEM certificate: " + openssl_error());
  return cert;
}

TimeNs asn1_time_ns(const ASN1_TIME* t, const fs::path& p) {
  std::tm tm{};
  if (ASN1_TIME_to_tm(t, &tm) != 1) throw ConfigError("'" + p.string() + "': unreadable validity date");
  return static_cast<TimeNs>(timegm(&tm)) * kNsPerSecond;
}

/// Throws when `now` is outside [v.not_before, v.not_after], naming the file and the date.
void check_validity(const Validity& v, TimeNs now, const std::string& what, const fs::path& p,
                    const std::string& fix) {
  if (now < v.not_before)
    throw ConfigError(what + " '" + p.string() + "' is not valid before " + date(v.not_before) + "; " + fix);
  if (now > v.not_after)
    throw ConfigError(what + " '" + p.string() + "' expired on " + date(v.not_after) + "; " + fix);
}

Validity certificate_validity(const X509* cert, const fs::path& p) {
  return {asn1_time_ns(X509_get0_notBefore(cert), p), asn1_time_ns(X509_get0_notAfter(cert), p)};
}

/// The signed text of an S/MIME document, verified against `ca` as Cyclone's access control does
/// (PKCS7_verify, the CA alone in the store, text mode). Throws naming the file.
std::string verified_smime(const fs::path& p, X509* ca, const std::string& what, const fs::path& ca_file) {
  require_file(p, what);
  BioPtr in(BIO_new_file(p.c_str(), "r"));
  BIO* content = nullptr;
  Pkcs7Ptr p7(in ? SMIME_read_PKCS7(in.get(), &content) : nullptr);
  BioPtr content_owner(content);
  if (!p7) throw ConfigError(what + " '" + p.string() + "' is not an S/MIME signed document: " + openssl_error());
  StorePtr store(X509_STORE_new());
  X509_STORE_add_cert(store.get(), ca);
  BioPtr out(BIO_new(BIO_s_mem()));
  if (PKCS7_verify(p7.get(), nullptr, store.get(), content, out.get(), PKCS7_TEXT) != 1)
    throw ConfigError(what + " '" + p.string() + "' is not signed by the permissions CA '" + ca_file.string() +
                      "' (" + openssl_error() + ")");
  char* data = nullptr;
  const long n = BIO_get_mem_data(out.get(), &data);
  return std::string(data, static_cast<std::size_t>(n > 0 ? n : 0));
}

std::string element_text(std::string_view xml, const std::string& name) {
  const std::string open = "<" + name + ">", close = "</" + name + ">";
  const auto b = xml.find(open);
  if (b == std::string_view::npos) throw ConfigError("permissions: no <" + name + "> in the grant's <validity>");
  const auto e = xml.find(close, b + open.size());
  if (e == std::string_view::npos) throw ConfigError("permissions: <" + name + "> is not closed");
  return std::string(xml.substr(b + open.size(), e - b - open.size()));
}

TimeNs xml_date(std::string_view xml, const std::string& name) {
  const std::string text = element_text(xml, name);
  try {
    return parse_utc_iso8601(text);
  } catch (const std::exception& e) {
    throw ConfigError("permissions: <" + name + "> '" + text + "' is not a UTC date YYYY-MM-DDThh:mm:ssZ (" + e.what() +
                      ")");
  }
}

std::string uri(const fs::path& p) { return "file:" + fs::absolute(p).lexically_normal().string(); }

}  // namespace

KeystoreFiles keystore_files(const fs::path& dir, const std::string& identity) {
  if (identity.empty() || identity.find('/') != std::string::npos || identity == "." || identity == "..")
    throw ConfigError("--identity: '" + identity + "' is not an identity name (e.g. plant, operator, observer)");
  KeystoreFiles f;
  f.dir = dir;
  f.identity = identity;
  f.identity_ca = dir / "identity_ca.pem";
  f.permissions_ca = dir / "permissions_ca.pem";
  f.governance = dir / "governance.p7s";
  f.crl = dir / "crl.pem";
  const fs::path id = dir / "identities" / identity;
  f.certificate = id / "cert.pem";
  f.private_key = id / "key.pem";
  f.permissions = id / "permissions.p7s";
  return f;
}

Validity permissions_validity(std::string_view xml) {
  const auto b = xml.find("<validity>");
  if (b == std::string_view::npos) throw ConfigError("permissions: the grant has no <validity>");
  const auto e = xml.find("</validity>", b);
  if (e == std::string_view::npos) throw ConfigError("permissions: <validity> is not closed");
  const std::string_view v = xml.substr(b, e - b);
  Validity out{xml_date(v, "not_before"), xml_date(v, "not_after")};
  if (out.not_after < out.not_before) throw ConfigError("permissions: <not_after> is before <not_before>");
  return out;
}

void check_keystore(const KeystoreFiles& f, TimeNs now) {
  const fs::path& dir = f.dir;
  std::error_code ec;
  if (!fs::is_directory(dir, ec))
    throw ConfigError("--keystore: '" + dir.string() + "' is not a directory (create one: deploy/pki.sh init " +
                      dir.string() + ")");
  if (!fs::is_directory(dir / "identities" / f.identity, ec))
    throw ConfigError("--identity: no identity '" + f.identity + "' in '" + (dir / "identities").string() +
                      "' (add one: deploy/pki.sh add-operator " + dir.string() + " " + f.identity +
                      " --role operator|observer)");
  const std::string renew = "renew it: deploy/pki.sh renew " + dir.string() + " " + f.identity;
  const std::string new_ca = "the keystore's CA has expired: make a new keystore (deploy/pki.sh init)";
  auto id_ca = read_certificate(f.identity_ca, "identity CA");
  check_validity(certificate_validity(id_ca.get(), f.identity_ca), now, "identity CA", f.identity_ca, new_ca);
  auto perm_ca = read_certificate(f.permissions_ca, "permissions CA");
  check_validity(certificate_validity(perm_ca.get(), f.permissions_ca), now, "permissions CA", f.permissions_ca,
                 new_ca);
  auto cert = read_certificate(f.certificate, "identity certificate");
  check_validity(certificate_validity(cert.get(), f.certificate), now, "identity certificate", f.certificate, renew);
  if (X509_check_issued(id_ca.get(), cert.get()) != X509_V_OK || X509_verify(cert.get(), X509_get0_pubkey(id_ca.get())) != 1)
    throw ConfigError("identity certificate '" + f.certificate.string() + "' was not issued by the identity CA '" +
                      f.identity_ca.string() + "'");
  require_file(f.private_key, "private key");
  if (fs::exists(f.crl, ec)) require_file(f.crl, "revocation list");
  verified_smime(f.governance, perm_ca.get(), "governance", f.permissions_ca);
  const std::string doc = verified_smime(f.permissions, perm_ca.get(), "permissions", f.permissions_ca);
  Validity v;
  try {
    v = permissions_validity(doc);
  } catch (const ConfigError& e) {
    throw ConfigError("'" + f.permissions.string() + "': " + e.what());
  }
  check_validity(v, now, "permissions", f.permissions, renew);
}

void set_security_properties(dds_qos_t* qos, const KeystoreFiles& f) {
  const std::pair<const char*, std::string> props[] = {
      {"dds.sec.auth.library.path", "dds_security_auth"},
      {"dds.sec.auth.library.init", "init_authentication"},
      {"dds.sec.auth.library.finalize", "finalize_authentication"},
      {"dds.sec.crypto.library.path", "dds_security_crypto"},
      {"dds.sec.crypto.library.init", "init_crypto"},
      {"dds.sec.crypto.library.finalize", "finalize_crypto"},
      {"dds.sec.access.library.path", "dds_security_ac"},
      {"dds.sec.access.library.init", "init_access_control"},
      {"dds.sec.access.library.finalize", "finalize_access_control"},
      {"dds.sec.auth.identity_ca", uri(f.identity_ca)},
      {"dds.sec.auth.identity_certificate", uri(f.certificate)},
      {"dds.sec.auth.private_key", uri(f.private_key)},
      {"dds.sec.access.permissions_ca", uri(f.permissions_ca)},
      {"dds.sec.access.governance", uri(f.governance)},
      {"dds.sec.access.permissions", uri(f.permissions)}};
  for (const auto& [name, value] : props) dds_qset_prop(qos, name, value.c_str());
  std::error_code ec;
  if (fs::exists(f.crl, ec)) dds_qset_prop(qos, "org.eclipse.cyclonedds.sec.auth.crl", uri(f.crl).c_str());
}

bool apply_security(dds_qos_t* qos) {
  if (!installed) return false;
  set_security_properties(qos, *installed);
  return true;
}

void use_security(const fs::path& dir, const std::string& identity) {
  // lmt-drive's parts call this from their own threads, each with the process's one identity:
  // the first installs it, the others find it installed.
  static std::mutex mutex;
  std::lock_guard<std::mutex> lock(mutex);
  const KeystoreFiles f = keystore_files(dir, identity);
  if (installed && installed->dir == f.dir && installed->identity == f.identity) return;
  check_keystore(f, Clock::wall_now());
  if (installed)
    spdlog::warn("DDS Security: identity '{}' from keystore {} replaces '{}' for the participants made from now on",
                 identity, dir.string(), installed->identity);
  installed = f;
  spdlog::info("DDS Security: identity '{}' from keystore {}", identity, dir.string());
}

namespace {
/// The GUID prefix a certificate's subject gives (get_adjusted_participant_guid of Cyclone's
/// authentication plugin: 1 bit set, then 47 bits of the SHA-256 of the subject's DER).
std::optional<std::array<unsigned char, 6>> subject_prefix(X509* cert) {
  unsigned char* der = nullptr;
  const int n = i2d_X509_NAME(X509_get_subject_name(cert), &der);
  if (n <= 0) return std::nullopt;
  unsigned char hash[SHA256_DIGEST_LENGTH];
  SHA256(der, static_cast<std::size_t>(n), hash);
  OPENSSL_free(der);
  std::array<unsigned char, 6> p{};
  unsigned char high = 0x80;
  for (int i = 0; i < 6; ++i) {
    p[static_cast<std::size_t>(i)] = static_cast<unsigned char>(high | hash[i] >> 1);
    high = static_cast<unsigned char>(hash[i] << 7);
  }
  return p;
}

X509Ptr read_pem(const fs::path& p) {
  BioPtr bio(BIO_new_file(p.c_str(), "r"));
  return X509Ptr(bio ? PEM_read_bio_X509(bio.get(), nullptr, nullptr, nullptr) : nullptr);
}

/// Each identity of the keystore with the GUID prefix its certificate gives (read once).
std::vector<std::pair<std::array<unsigned char, 6>, std::string>> guid_prefixes(const fs::path& dir) {
  std::vector<std::pair<std::array<unsigned char, 6>, std::string>> out;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir / "identities", ec)) {
    X509Ptr cert = read_pem(e.path() / "cert.pem");
    if (!cert) continue;
    if (const auto p = subject_prefix(cert.get())) out.emplace_back(*p, e.path().filename().string());
  }
  ERR_clear_error();
  return out;
}
}  // namespace

namespace {
using CrlPtr = std::unique_ptr<X509_CRL, Deleter<X509_CRL, X509_CRL_free>>;

struct RevocationCache {
  std::mutex mutex;
  std::int64_t checked_ns = -1;  ///< monotonic, the last look at crl.pem
  fs::file_time_type mtime{};
  std::uintmax_t size = 0;
  std::vector<std::pair<std::array<unsigned char, 6>, std::string>> revoked;
};

/// The revoked prefixes from crl.pem and the certificates of identities/ and revoked/.
std::vector<std::pair<std::array<unsigned char, 6>, std::string>> read_revocations(const KeystoreFiles& ks) {
  std::vector<std::pair<std::array<unsigned char, 6>, std::string>> out;
  BioPtr bio(BIO_new_file(ks.crl.c_str(), "r"));
  CrlPtr crl(bio ? PEM_read_bio_X509_CRL(bio.get(), nullptr, nullptr, nullptr) : nullptr);
  X509Ptr ca = read_pem(ks.identity_ca);
  if (!crl || !ca || X509_CRL_verify(crl.get(), X509_get0_pubkey(ca.get())) != 1) {
    spdlog::warn("DDS Security: '{}' is not a revocation list signed by the identity CA; no revocation applied",
                 ks.crl.string());
    ERR_clear_error();
    return out;
  }
  std::vector<std::array<unsigned char, 6>> live;
  std::vector<std::pair<std::array<unsigned char, 6>, std::string>> listed;
  std::error_code ec;
  for (const char* sub : {"identities", "revoked"}) {
    for (const auto& e : fs::directory_iterator(ks.dir / sub, ec)) {
      X509Ptr cert = read_pem(e.path() / "cert.pem");
      if (!cert) continue;
      const auto prefix = subject_prefix(cert.get());
      if (!prefix) continue;
      X509_REVOKED* entry = nullptr;
      if (X509_CRL_get0_by_cert(crl.get(), &entry, cert.get()) == 1) listed.emplace_back(*prefix, e.path().filename().string());
      else if (std::string(sub) == "identities") live.push_back(*prefix);
    }
  }
  for (const auto& [prefix, name] : listed)
    if (std::find(live.begin(), live.end(), prefix) == live.end()) out.emplace_back(prefix, name);
  ERR_clear_error();
  return out;
}
}  // namespace

std::optional<std::string> revoked_identity(const unsigned char* prefix) {
  if (!installed) return std::nullopt;
  static RevocationCache cache;
  std::lock_guard<std::mutex> lock(cache.mutex);
  const std::int64_t now = Clock::monotonic_ns();
  if (cache.checked_ns < 0 || now - cache.checked_ns >= 500'000'000) {
    cache.checked_ns = now;
    std::error_code ec;
    const auto mtime = fs::last_write_time(installed->crl, ec);
    const auto size = ec ? 0 : fs::file_size(installed->crl, ec);
    if (!ec && (mtime != cache.mtime || size != cache.size)) {
      cache.mtime = mtime;
      cache.size = size;
      cache.revoked = read_revocations(*installed);
      std::string names;
      for (const auto& [p, n] : cache.revoked) names += (names.empty() ? "" : ", ") + n;
      spdlog::info("DDS Security: revocation list {} read: {}", installed->crl.string(),
                   names.empty() ? std::string("no identity revoked") : "revoked: " + names);
    }
  }
  for (const auto& [p, name] : cache.revoked)
    if (std::memcmp(p.data(), prefix, p.size()) == 0) return name;
  return std::nullopt;
}


std::optional<std::string> identity_of_guid(const unsigned char* prefix) {
  if (!installed) return std::nullopt;
  static std::mutex mutex;
  static std::optional<std::vector<std::pair<std::array<unsigned char, 6>, std::string>>> known;
  std::lock_guard<std::mutex> lock(mutex);
  if (!known) known = guid_prefixes(installed->dir);
  for (const auto& [p, name] : *known)
    if (std::memcmp(p.data(), prefix, p.size()) == 0) return name;
  return std::nullopt;
}

namespace {
/// `of` applied to the participant GUID of writer `publication` matched by `reader`.
std::optional<std::string> of_writer_participant(dds_entity_t reader, dds_instance_handle_t publication,
                                                 std::optional<std::string> (*of)(const unsigned char*)) {
  if (!installed) return std::nullopt;
  dds_builtintopic_endpoint_t* ep = dds_get_matched_publication_data(reader, publication);
  if (ep == nullptr) return std::nullopt;
  auto who = of(ep->participant_key.v);
  dds_builtintopic_free_endpoint(ep);
  return who;
}
}  // namespace

std::optional<std::string> writer_identity(dds_entity_t reader, dds_instance_handle_t publication) {
  return of_writer_participant(reader, publication, identity_of_guid);
}

std::optional<std::string> revoked_writer(dds_entity_t reader, dds_instance_handle_t publication) {
  return of_writer_participant(reader, publication, revoked_identity);
}

namespace {
/// Which identities may write each daemon's Events: its own, and lmt-drive's for the three it holds.
constexpr std::pair<std::string_view, std::string_view> kEventSources[] = {
    {"plant", "lmt-plant"},
    {"axis-controller", "lmt-axis-controller"},
    {"mirror-controller", "lmt-mirror-controller"},
    {"ephemeris", "lmt-ephemeris"},
    {"telemetry", "lmt-telemetry"},
    {"drive", "lmt-plant"},
    {"drive", "lmt-axis-controller"},
    {"drive", "lmt-mirror-controller"}};
}  // namespace

bool event_source_permitted(std::string_view identity, std::string_view source) {
  for (const auto& [id, src] : kEventSources)
    if (id == identity && src == source) return true;
  return false;
}

std::optional<std::string> event_source_refusal(dds_entity_t reader, dds_instance_handle_t publication,
                                                const char* source) {
  if (!installed) return std::nullopt;
  const std::string src = source != nullptr ? std::string(source).substr(0, 64) : std::string();
  if (const auto revoked = revoked_writer(reader, publication))
    return "source '" + src + "' from identity '" + *revoked + "', which is revoked (crl.pem)";
  const auto who = writer_identity(reader, publication);
  if (!who)
    return "source '" + src + "' from a writer whose identity is not in the keystore's identities/";
  if (event_source_permitted(*who, src)) return std::nullopt;
  std::string own;
  for (const auto& [id, s] : kEventSources)
    if (id == *who) own += std::string(own.empty() ? "" : ", ") + std::string(s);
  return "source '" + src + "' from identity '" + *who + "', which writes " +
         (own.empty() ? std::string("no Events") : "the Events of " + own + " only");
}

std::optional<std::string> security_identity() {
  if (!installed) return std::nullopt;
  return installed->identity;
}

std::optional<KeystoreFiles> keystore_from(const std::optional<std::string>& keystore_flag,
                                           const std::optional<std::string>& identity_flag,
                                           const std::string& default_identity) {
  auto env = [](const char* name) -> std::optional<std::string> {
    const char* v = std::getenv(name);
    if (v == nullptr || *v == '\0') return std::nullopt;
    return std::string(v);
  };
  const auto keystore = keystore_flag ? keystore_flag : env("LMT_KEYSTORE");
  auto identity = identity_flag ? identity_flag : env("LMT_IDENTITY");
  if (!keystore) {
    if (identity_flag) throw ConfigError("--identity: needs --keystore DIR (or LMT_KEYSTORE)");
    return std::nullopt;
  }
  if (keystore->empty()) throw ConfigError("--keystore: empty directory name");
  if (!identity) {
    if (default_identity.empty()) throw ConfigError("--keystore: needs --identity NAME (or LMT_IDENTITY)");
    identity = default_identity;
  }
  return keystore_files(*keystore, *identity);
}

}  // namespace lmt::dds
