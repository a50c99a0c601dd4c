// Several daemons in one process (lmt-drive): one keystore and one identity for all of them
// (service/colocation.hpp), or a clear refusal naming the flag and each part's value.
#include <gtest/gtest.h>

#include "service/colocation.hpp"
#include "util/config.hpp"

using lmt::ConfigError;
using lmt::service::colocated_identity;
using lmt::service::ColocatedPart;
using lmt::service::flag_value;

namespace {

std::vector<ColocatedPart> parts(std::vector<std::string> plant, std::vector<std::string> axis,
                                 std::vector<std::string> mirror = {"--domain", "1"}) {
  return {{"lmt-plant", std::move(plant)}, {"lmt-axis-controller", std::move(axis)},
          {"lmt-mirror-controller", std::move(mirror)}};
}

std::string refusal(const std::vector<ColocatedPart>& p, const std::string& ks = "", const std::string& id = "") {
  try {
    colocated_identity(p, ks, id);
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(Colocation, FlagValueIsTheNextWordUnlessItIsAFlag) {
  EXPECT_EQ(flag_value({"--domain", "3", "--keystore", "/ks"}, "--keystore"), "/ks");
  EXPECT_EQ(flag_value({"--keystore"}, "--keystore"), std::nullopt);
  EXPECT_EQ(flag_value({"--keystore", "--identity", "x"}, "--keystore"), std::nullopt);
  EXPECT_EQ(flag_value({"--identity", "x"}, "--keystore"), std::nullopt);
}

TEST(Colocation, UnsecuredPartsNeedNoIdentity) {
  EXPECT_EQ(colocated_identity(parts({"--domain", "1"}, {"--domain", "1"}), "", ""), std::nullopt);
  // LMT_IDENTITY alone (no keystore anywhere) is what each daemon ignores too.
  EXPECT_EQ(colocated_identity(parts({}, {}), "", "drive"), std::nullopt);
  const auto why = refusal(parts({"--identity", "plant"}, {}));
  EXPECT_NE(why.find("--identity: needs --keystore"), std::string::npos) << why;
}

TEST(Colocation, SecuredPartsShareOneKeystoreAndRunAsDriveByDefault) {
  EXPECT_EQ(colocated_identity(parts({"--keystore", "/ks"}, {"--keystore", "/ks"}, {"--keystore", "/ks"}), "", ""),
            "drive");
  // The environment's keystore counts for a part that gives none; its identity for all.
  EXPECT_EQ(colocated_identity(parts({"--keystore", "/ks"}, {}, {}), "/ks", ""), "drive");
  EXPECT_EQ(colocated_identity(parts({}, {}, {}), "/ks", "bench"), "bench");
  EXPECT_EQ(colocated_identity(parts({"--keystore", "/ks", "--identity", "drive"}, {}, {}), "/ks", ""), "drive");
}

TEST(Colocation, PartsThatDisagreeAreRefusedNamingEachPartsValue) {
  auto why = refusal(parts({"--keystore", "/a"}, {"--keystore", "/b"}, {"--keystore", "/a"}));
  EXPECT_NE(why.find("--keystore: the parts of one process share one keystore"), std::string::npos) << why;
  EXPECT_NE(why.find("lmt-plant: '/a', lmt-axis-controller: '/b', lmt-mirror-controller: '/a'"), std::string::npos)
      << why;
  why = refusal(parts({"--keystore", "/a"}, {}));
  EXPECT_NE(why.find("lmt-axis-controller: (none)"), std::string::npos) << why;
  why = refusal(parts({"--keystore", "/a", "--identity", "plant"}, {"--keystore", "/a", "--identity", "axis-controller"},
                      {"--keystore", "/a"}));
  EXPECT_NE(why.find("--identity: the parts of one process authenticate as one identity"), std::string::npos) << why;
  EXPECT_NE(why.find("lmt-plant: 'plant', lmt-axis-controller: 'axis-controller', lmt-mirror-controller: (none)"),
            std::string::npos)
      << why;
  // The environment's identity against a part's own: refused too.
  why = refusal(parts({"--keystore", "/a", "--identity", "drive"}, {"--keystore", "/a"}, {"--keystore", "/a"}), "",
                "plant");
  EXPECT_NE(why.find("lmt-axis-controller: 'plant'"), std::string::npos) << why;
}

TEST(Colocation, PartsOfOneKindRunAsThatDaemonsIdentity) {
  const std::vector<ColocatedPart> two{{"lmt-ephemeris", {"--keystore", "/k", "--mount-id", "a"}},
                                       {"lmt-ephemeris", {"--keystore", "/k", "--mount-id", "b"}}};
  EXPECT_EQ(colocated_identity(two, "", ""), "ephemeris");
  EXPECT_EQ(colocated_identity(two, "", "other"), "other");
}
