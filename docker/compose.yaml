# docker compose -f docker/compose.yaml up --build    (then http://localhost:8000/viewer)
services:
  imos:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: imos-service:0.1.0
    ports:
      - "8000:8000"
    environment:
      IMOS_STORE_MAX_ITEMS: "512"
      IMOS_STORE_MAX_AGE_S: "86400"
      IMOS_STORE_MAX_BYTES: "268435456"
      IMOS_MAX_BODY_BYTES: "16384"
      IMOS_CORS_ORIGINS: "*"
    volumes:
      - motions:/var/lib/imos/motions   # generated motions survive restarts (share it between replicas)
    restart: unless-stopped
    stop_grace_period: 10s
    deploy:
      resources:
        limits:
          cpus: "2"
          memory: 2g

volumes:
  motions: {}
