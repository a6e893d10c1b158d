# docker compose -f docker/compose.yaml up --build
name: cloudforest
services:
  server:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: cloudforest-server
    command: ["serve", "--host", "0.0.0.0", "--port", "8750", "--cache", "/cache",
              "--world", "mixed-300", "--workers", "1", "--cache-size", "2"]
    ports:
      - "8750:8750"
    volumes:
      - cloudforest-cache:/cache
    init: true              # reaps the bake worker processes if one dies
    restart: unless-stopped

volumes:
  cloudforest-cache:
