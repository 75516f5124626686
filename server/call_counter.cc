#include "server/call_counter.h"

namespace topomap::server {

// Lives exactly as long as its call; changes nothing in it.
class CallCounter::Interceptor final : public grpc::experimental::Interceptor {
 public:
  explicit Interceptor(CallCounter* counter) : counter_(counter) {
    counter_->Enter();
  }
  ~Interceptor() override { counter_->Exit(); }
  void Intercept(grpc::experimental::InterceptorBatchMethods* m) override {
    m->Proceed();
  }

 private:
  CallCounter* const counter_;
};

class CallCounter::Factory final
    : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  explicit Factory(CallCounter* counter) : counter_(counter) {}
  grpc::experimental::Interceptor* CreateServerInterceptor(
      grpc::experimental::ServerRpcInfo*) override {
    return new Interceptor(counter_);
  }

 private:
  CallCounter* const counter_;
};

std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>
CallCounter::InterceptorFactory() {
  return std::make_unique<Factory>(this);
}

void CallCounter::Enter() {
  std::lock_guard lock(mu_);
  ++active_;
}

void CallCounter::Exit() {
  bool idle;
  {
    std::lock_guard lock(mu_);
    idle = --active_ == 0;
  }
  if (idle) idle_.notify_all();
}

int CallCounter::active() const {
  std::lock_guard lock(mu_);
  return active_;
}

bool CallCounter::WaitIdle(std::chrono::milliseconds timeout) {
  std::unique_lock lock(mu_);
  return idle_.wait_for(lock, timeout, [&] { return active_ == 0; });
}

}  // namespace topomap::server
