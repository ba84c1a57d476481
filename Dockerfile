# Multi-stage build: a dependency-caching build stage, then a slim runtime.
FROM rust:1-slim-bookworm AS build
WORKDIR /src
# Build the dependencies alone first so source edits do not rebuild them.
COPY Cargo.toml Cargo.lock ./
# Every [[bench]] in Cargo.toml needs a stub here, or the manifest fails to load.
RUN mkdir -p src benches \
 && echo 'fn main() {}' > src/main.rs \
 && touch src/lib.rs \
 && for b in $(sed -n 's/^name = "\(.*\)"$/\1/p' Cargo.toml | grep -v '^feedopt$'); do echo 'fn main() {}' > benches/$b.rs; done \
 && cargo build --release --locked \
 && rm -rf src benches
COPY src src
COPY benches benches
# sqlx::migrate! embeds these at compile time.
COPY migrations migrations
COPY build.rs build.rs
RUN touch src/main.rs src/lib.rs && cargo build --release --locked

FROM debian:bookworm-slim
RUN useradd --system --uid 10001 --create-home feedopt
COPY --from=build /src/target/release/feedopt /usr/local/bin/feedopt
USER feedopt
WORKDIR /home/feedopt
# Studies go to feedopt.db here; mount a volume to keep them.
VOLUME /home/feedopt
EXPOSE 8080
ENTRYPOINT ["feedopt"]
CMD ["serve", "--bind", "0.0.0.0:8080", "--db", "sqlite:///home/feedopt/feedopt.db"]
