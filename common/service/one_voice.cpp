#include "service/one_voice.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>

#include "util/clock.hpp"

namespace lmt::service {

OneVoice::Verdict OneVoice::judge(std::uint64_t writer, std::int64_t now_ns) {
  if (writer == voice_) {
    last_heard_ns_ = now_ns;
    return Verdict::follow;
  }
  if (voice_ == 0 || now_ns - last_heard_ns_ > takeover_ns_) {
    previous_ = voice_;
    voice_ = writer;
    last_heard_ns_ = now_ns;
    std::erase(reported_, writer);
    return Verdict::adopt;
  }
  ++refused_;
  if (std::find(reported_.begin(), reported_.end(), writer) != reported_.end()) return Verdict::refuse;
  if (reported_.size() < kMaxRemembered) {
    reported_.push_back(writer);
    return Verdict::refuse_new;
  }
  if (overflow_reported_) return Verdict::refuse;
  overflow_reported_ = true;
  return Verdict::refuse_new;
}

bool StreamVoice::accept(const dds_sample_info_t& info) {
  const auto writer = static_cast<std::uint64_t>(info.publication_handle);
  switch (voice_.judge(writer, Clock::monotonic_ns())) {
    case OneVoice::Verdict::follow: return true;
    case OneVoice::Verdict::adopt: {
      const std::string before = std::exchange(voice_guid_, dds::writer_guid(reader_, info.publication_handle));
      if (voice_.previous() == 0) spdlog::info("{}: following writer {}", stream_, voice_guid_);
      else
        events_.info("voice_changed", fmt::format("{}: writer {} silent; now following writer {} (a restarted peer)",
                                                  stream_, before, voice_guid_));
      return true;
    }
    case OneVoice::Verdict::refuse_new:
      events_.error("second_writer",
                    fmt::format("{}: a second writer {} for this mount besides {}, which is followed; its samples are "
                                "refused (reported once per writer; {} refused so far)",
                                stream_, dds::writer_guid(reader_, info.publication_handle), voice_guid_,
                                voice_.refused()));
      return false;
    case OneVoice::Verdict::refuse: return false;
  }
  return false;
}

}  // namespace lmt::service
