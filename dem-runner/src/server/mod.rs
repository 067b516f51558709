//! The gRPC job service (DESIGN §9), built on the same library calls as `dem-runner run`.
//!
//! Wire types (`bemdem_proto::v1`) are converted to domain types here and only here.

use bemdem_proto::v1::bemdem_server::{Bemdem, BemdemServer};
use bemdem_proto::v1::{GetServerInfoRequest, ServerInfo};
use tonic::{Request, Response, Status};

use bem_assembler::store::SCHEMA_VERSION as STORE_SCHEMA_VERSION;

/// The service implementation.
#[derive(Debug, Default)]
pub struct BemdemService;

#[tonic::async_trait]
impl Bemdem for BemdemService {
    async fn get_server_info(
        &self,
        _request: Request<GetServerInfoRequest>,
    ) -> Result<Response<ServerInfo>, Status> {
        Ok(Response::new(ServerInfo {
            name: env!("CARGO_PKG_NAME").into(),
            version: env!("CARGO_PKG_VERSION").into(),
            store_schema_version: STORE_SCHEMA_VERSION,
        }))
    }
}

/// The service wrapped for a tonic router.
pub fn service() -> BemdemServer<BemdemService> {
    BemdemServer::new(BemdemService)
}

#[cfg(test)]
mod tests {
    use super::*;
    use bemdem_proto::v1::bemdem_client::BemdemClient;
    use tokio::net::TcpListener;
    use tokio_stream::wrappers::TcpListenerStream;

    #[tokio::test]
    async fn server_info_round_trips_over_loopback() {
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
        let server = tokio::spawn(
            tonic::transport::Server::builder().add_service(service()).serve_with_incoming_shutdown(
                TcpListenerStream::new(listener),
                async {
                    let _ = stop_rx.await;
                },
            ),
        );
        let mut client = BemdemClient::connect(format!("http://{addr}")).await.unwrap();
        let info = client.get_server_info(GetServerInfoRequest {}).await.unwrap().into_inner();
        assert_eq!(info.name, "dem-runner");
        assert_eq!(info.version, env!("CARGO_PKG_VERSION"));
        assert_eq!(info.store_schema_version, STORE_SCHEMA_VERSION);
        stop_tx.send(()).unwrap();
        server.await.unwrap().unwrap();
    }
}
